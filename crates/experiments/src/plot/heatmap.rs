//! A labelled matrix of counts (`atx sweep`: claims reproduced per cell).

use std::path::Path;

use anyhow::{Result, bail};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::*;

/// What a count heat map shows: `counts[row][col]` out of `total`, each
/// cell labelled `count/total` and, if given, a second line of `notes`.
pub struct CountMap<'a> {
    /// Title above the matrix.
    pub title: &'a str,
    /// What the rows vary (left of the row labels).
    pub row_axis: &'a str,
    /// What the columns vary (above the column labels).
    pub col_axis: &'a str,
    /// One label per row.
    pub rows: &'a [String],
    /// One label per column.
    pub cols: &'a [String],
    /// The counts, row by row.
    pub counts: &'a [Vec<usize>],
    /// A short second line per cell (e.g. onsets), row by row.
    pub notes: &'a [Vec<String>],
    /// The largest possible count.
    pub total: usize,
}

const MARGIN: i32 = 20;
const TITLE_HEIGHT: i32 = 44;
const AXIS_HEIGHT: i32 = 28;
const CELL_W: i32 = 150;
const CELL_H: i32 = 70;
const FONT_SIZE: f64 = 15.0;

/// Text of `size` px in `color`, anchored at `pos`.
fn style<'a>(size: f64, color: &'a RGBColor, pos: Pos) -> TextStyle<'a> {
    TextStyle::from((FONT, size).into_font()).color(color).pos(pos)
}

struct CountFigure<'a> {
    map: &'a CountMap<'a>,
    label_width: i32,
}

impl<'a> CountFigure<'a> {
    fn plan(map: &'a CountMap<'a>) -> Result<Self> {
        if map.rows.is_empty() || map.cols.is_empty() {
            bail!("the matrix is empty");
        }
        if map.counts.len() != map.rows.len() || map.counts.iter().any(|r| r.len() != map.cols.len()) {
            bail!("the counts are not {} x {}", map.rows.len(), map.cols.len());
        }
        if map.notes.len() != map.rows.len() || map.notes.iter().any(|r| r.len() != map.cols.len()) {
            bail!("the notes are not {} x {}", map.rows.len(), map.cols.len());
        }
        let mut label_width = text_size(map.row_axis, FONT_SIZE)?.0 as i32;
        for r in map.rows {
            label_width = label_width.max(text_size(r, FONT_SIZE)?.0 as i32);
        }
        Ok(Self {
            map,
            label_width: label_width + 16,
        })
    }

    fn origin(&self) -> (i32, i32) {
        (MARGIN + self.label_width, MARGIN + TITLE_HEIGHT + 2 * AXIS_HEIGHT)
    }
}

impl Figure for CountFigure<'_> {
    fn size(&self) -> (u32, u32) {
        let (x0, y0) = self.origin();
        let w = x0 + CELL_W * self.map.cols.len() as i32 + MARGIN;
        let h = y0 + CELL_H * self.map.rows.len() as i32 + MARGIN;
        (w as u32, h as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(de)?;
        let map = self.map;
        let (x0, y0) = self.origin();
        let centred = Pos::new(HPos::Center, VPos::Center);
        root.draw(&Text::new(
            map.title,
            (MARGIN, MARGIN + TITLE_HEIGHT / 2),
            style(20.0, &BLACK, Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(de)?;
        let grid_w = CELL_W * map.cols.len() as i32;
        root.draw(&Text::new(
            map.col_axis,
            (x0 + grid_w / 2, MARGIN + TITLE_HEIGHT + AXIS_HEIGHT / 2),
            style(FONT_SIZE, &BLACK, centred),
        ))
        .map_err(de)?;
        root.draw(&Text::new(
            map.row_axis,
            (MARGIN, y0 - AXIS_HEIGHT / 2),
            style(FONT_SIZE, &BLACK, Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(de)?;
        for (j, label) in map.cols.iter().enumerate() {
            let x = x0 + CELL_W * j as i32 + CELL_W / 2;
            root.draw(&Text::new(
                label.as_str(),
                (x, y0 - AXIS_HEIGHT / 2),
                style(FONT_SIZE, &BLACK, centred),
            ))
            .map_err(de)?;
        }
        for (i, label) in map.rows.iter().enumerate() {
            let y = y0 + CELL_H * i as i32;
            root.draw(&Text::new(
                label.as_str(),
                (MARGIN, y + CELL_H / 2),
                style(FONT_SIZE, &BLACK, Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(de)?;
            for (j, &count) in map.counts[i].iter().enumerate() {
                let x = x0 + CELL_W * j as i32;
                let fill = viridis(count as f64 / map.total.max(1) as f64);
                root.draw(&Rectangle::new([(x, y), (x + CELL_W, y + CELL_H)], fill.filled()))
                    .map_err(de)?;
                root.draw(&Rectangle::new(
                    [(x, y), (x + CELL_W, y + CELL_H)],
                    WHITE.stroke_width(2),
                ))
                .map_err(de)?;
                let ink = contrast(fill);
                root.draw(&Text::new(
                    format!("{count}/{}", map.total),
                    (x + CELL_W / 2, y + CELL_H / 2 - 10),
                    style(19.0, &ink, centred),
                ))
                .map_err(de)?;
                root.draw(&Text::new(
                    map.notes[i][j].as_str(),
                    (x + CELL_W / 2, y + CELL_H / 2 + 15),
                    style(12.0, &ink, centred),
                ))
                .map_err(de)?;
            }
        }
        Ok(())
    }
}

/// Draws `map` to `path` (SVG or PNG), atomically.
pub fn write_count_map(map: &CountMap<'_>, path: &Path, format: ImageFormat) -> Result<()> {
    let draw = || -> Result<()> {
        register_fonts()?;
        save(&CountFigure::plan(map)?, path, format)
    };
    draw().with_context(|| format!("cannot draw {}", path.display()))
}
