//! The value heat map with the policy's arrows (`atx solve --svg/--png`).

use std::path::Path;

use action_transfer::gridworld::{CellKind, GridLayout};
use anyhow::{Result, bail};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::*;

/// What a policy heat map shows.
pub struct PolicyMap<'a> {
    /// The grid.
    pub layout: &'a GridLayout,
    /// `V(s)` per state.
    pub values: &'a [f64],
    /// Per state: the action's direction index (0 N, 1 S, 2 E, 3 W) and `p`,
    /// or `None` for goal and quicksand cells.
    pub actions: &'a [Option<(usize, f64)>],
    /// Title above the map.
    pub title: &'a str,
}

const WALL: RGBColor = RGBColor(64, 64, 64);
const QUICKSAND: RGBColor = RGBColor(150, 100, 50);
const QUICKSAND_HATCH: RGBColor = RGBColor(105, 65, 28);
const GOAL: RGBColor = RGBColor(255, 255, 255);

/// Where everything of a policy map goes, in pixels.
pub(super) struct PolicyFigure<'a> {
    map: &'a PolicyMap<'a>,
    pub(super) width: u32,
    pub(super) height: u32,
    cell: i32,
    grid: (i32, i32),
    bar: (i32, i32, i32, i32),
    lo: f64,
    hi: f64,
    ticks: Vec<(f64, String)>,
}

const MAP_MARGIN: i32 = 20;
const MAP_TITLE_HEIGHT: i32 = 48;
const MAP_TITLE_FONT: f64 = 22.0;
const MAP_TICK_FONT: f64 = 14.0;
const MAP_BAR_WIDTH: i32 = 22;
const MAP_BAR_GAP: i32 = 24;
const MAP_MIN_BAR_HEIGHT: i32 = 160;
/// Cells smaller than this get no arrow.
const MIN_ARROW_CELL: i32 = 12;
/// Cells smaller than this get no `p` text (it would be unreadable).
const MIN_TEXT_CELL: i32 = 26;

impl<'a> PolicyFigure<'a> {
    pub(super) fn plan(map: &'a PolicyMap<'a>) -> Result<Self> {
        let layout = map.layout;
        let (rows, cols) = (layout.rows(), layout.cols());
        if rows == 0 || cols == 0 {
            bail!("the grid is empty");
        }
        let n = layout.n_states();
        if map.values.len() != n {
            bail!("{} values for {n} states", map.values.len());
        }
        if map.actions.len() != n {
            bail!("{} actions for {n} states", map.actions.len());
        }
        if let Some(s) = map.values.iter().position(|v| !v.is_finite()) {
            bail!("the value of state {s} is not finite");
        }
        for (s, a) in map.actions.iter().enumerate() {
            if let Some((d, p)) = a {
                if *d > 3 {
                    bail!("state {s} has direction {d}; directions are 0 to 3");
                }
                if !p.is_finite() {
                    bail!("state {s} has a non-finite p");
                }
            }
        }
        // Colour range: the free cells' values; goal and quicksand are drawn
        // in their own colours and would only squash the scale.
        let free: Vec<f64> = (0..n)
            .filter(|&s| layout.kind_of(s) == CellKind::Empty)
            .map(|s| map.values[s])
            .collect();
        let shown = if free.is_empty() { map.values } else { &free[..] };
        let (mut lo, mut hi) = shown
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if hi - lo < 1e-12 * lo.abs().max(1.0) {
            let pad = (lo.abs() * 0.05).max(0.5);
            (lo, hi) = (lo - pad, hi + pad);
        }
        let ticks = nice_ticks(lo, hi);

        let cell = (1200 / cols as i64).min(1000 / rows as i64).clamp(2, 60) as i32;
        let (gw, gh) = (cell * cols as i32, cell * rows as i32);
        let bar_h = gh.max(MAP_MIN_BAR_HEIGHT);
        let mut label_w = 0;
        for (_, label) in &ticks {
            label_w = label_w.max(text_size(label, MAP_TICK_FONT)?.0 as i32);
        }
        let content_w = gw + MAP_BAR_GAP + MAP_BAR_WIDTH + 6 + 4 + label_w;
        let title_w = text_size(map.title, MAP_TITLE_FONT)?.0 as i32;
        let width = (content_w + 2 * MAP_MARGIN)
            .max(title_w + 2 * MAP_MARGIN)
            .max(240);
        let height = MAP_TITLE_HEIGHT + bar_h + MAP_MARGIN;
        let x0 = (width - content_w) / 2;
        let grid = (x0, MAP_TITLE_HEIGHT);
        let bar = (x0 + gw + MAP_BAR_GAP, MAP_TITLE_HEIGHT, MAP_BAR_WIDTH, bar_h);
        Ok(Self {
            map,
            width: width as u32,
            height: height as u32,
            cell,
            grid,
            bar,
            lo,
            hi,
            ticks,
        })
    }

    fn colour(&self, v: f64) -> RGBColor {
        viridis((v - self.lo) / (self.hi - self.lo))
    }

    fn draw_cell<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        row: usize,
        col: usize,
    ) -> Result<()> {
        let layout = self.map.layout;
        let s = self.cell;
        let (x0, y0) = (self.grid.0 + col as i32 * s, self.grid.1 + row as i32 * s);
        let (x1, y1) = (x0 + s, y0 + s);
        let kind = layout.kind(row, col);
        let state = layout.state_at(row, col);
        let fill = match (kind, state) {
            (CellKind::Wall, _) | (_, None) => WALL,
            (CellKind::Quicksand, _) => QUICKSAND,
            (CellKind::Goal, _) => GOAL,
            (CellKind::Empty, Some(st)) => self.colour(self.map.values[st]),
        };
        root.draw(&Rectangle::new([(x0, y0), (x1, y1)], fill.filled()))
            .map_err(de)?;
        let fs = f64::from(s);
        let centre = |dx: f64, dy: f64| (x0 + (fs * dx).round() as i32, y0 + (fs * dy).round() as i32);
        match (kind, state) {
            (CellKind::Quicksand, _) => {
                if s >= 6 {
                    // "/" hatching: lines u + w = c inside the cell, inset
                    // by a pixel so thick line ends stay inside.
                    let gap = (s / 5).max(3);
                    let style = QUICKSAND_HATCH.stroke_width((s / 30).max(1) as u32);
                    let (ix, iy, is) = (x0 + 1, y0 + 1, s - 2);
                    let mut c = gap;
                    while c < 2 * is {
                        let (ua, ub) = ((c - is).max(0), c.min(is));
                        root.draw(&PathElement::new(
                            vec![(ix + ua, iy + c - ua), (ix + ub, iy + c - ub)],
                            style,
                        ))
                        .map_err(de)?;
                        c += gap;
                    }
                }
                if s >= MIN_ARROW_CELL {
                    let font = TextStyle::from((FONT, fs * 0.6).into_font())
                        .color(&WHITE)
                        .pos(Pos::new(HPos::Center, VPos::Center));
                    root.draw(&Text::new("~", centre(0.5, 0.45), font)).map_err(de)?;
                }
            }
            (CellKind::Goal, _) if s >= 6 => {
                let font = TextStyle::from((FONT, fs * 0.55).into_font())
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Center, VPos::Center));
                root.draw(&Text::new("G", centre(0.5, 0.5), font)).map_err(de)?;
            }
            (CellKind::Empty, Some(st)) if s >= MIN_ARROW_CELL => {
                if let Some((dir, p)) = self.map.actions[st] {
                    let ink = contrast(fill);
                    let with_text = s >= MIN_TEXT_CELL;
                    let cy = if with_text { 0.4 } else { 0.5 };
                    self.draw_arrow(root, centre(0.5, cy), dir, ink)?;
                    if with_text {
                        let font = TextStyle::from((FONT, fs * 0.26).into_font())
                            .color(&ink)
                            .pos(Pos::new(HPos::Center, VPos::Center));
                        root.draw(&Text::new(format_p(p), centre(0.5, 0.82), font))
                            .map_err(de)?;
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// An arrow centred at `c` pointing in direction `dir` (0 N = up, 1 S, 2 E, 3 W).
    fn draw_arrow<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        c: (i32, i32),
        dir: usize,
        ink: RGBColor,
    ) -> Result<()> {
        let s = f64::from(self.cell);
        let (dx, dy) = match dir {
            0 => (0.0, -1.0),
            1 => (0.0, 1.0),
            2 => (1.0, 0.0),
            _ => (-1.0, 0.0),
        };
        let half = s * 0.25;
        let head = s * 0.2;
        let wing = s * 0.13;
        let at = |along: f64, across: f64| {
            let x = f64::from(c.0) + dx * along - dy * across;
            let y = f64::from(c.1) + dy * along + dx * across;
            (x.round() as i32, y.round() as i32)
        };
        let shaft = ((s / 22.0).round() as u32).max(1);
        root.draw(&PathElement::new(
            vec![at(-half, 0.0), at(half - head * 0.5, 0.0)],
            ink.stroke_width(shaft),
        ))
        .map_err(de)?;
        root.draw(&Polygon::new(
            vec![at(half, 0.0), at(half - head, wing), at(half - head, -wing)],
            ink.filled(),
        ))
        .map_err(de)?;
        Ok(())
    }

    fn draw_colour_bar<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let (bx, by, bw, bh) = self.bar;
        let slices = bh.min(128);
        for i in 0..slices {
            let ya = by + i * bh / slices;
            let yb = by + (i + 1) * bh / slices;
            // Top is the highest value.
            let t = 1.0 - (f64::from(i) + 0.5) / f64::from(slices);
            root.draw(&Rectangle::new([(bx, ya), (bx + bw, yb)], viridis(t).filled()))
                .map_err(de)?;
        }
        root.draw(&Rectangle::new(
            [(bx, by), (bx + bw, by + bh)],
            BLACK.stroke_width(1),
        ))
        .map_err(de)?;
        let font = TextStyle::from((FONT, MAP_TICK_FONT).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Center));
        for (v, label) in &self.ticks {
            let t = (v - self.lo) / (self.hi - self.lo);
            let y = by + bh - (t * f64::from(bh)).round() as i32;
            root.draw(&PathElement::new(
                vec![(bx + bw, y), (bx + bw + 6, y)],
                BLACK.stroke_width(1),
            ))
            .map_err(de)?;
            root.draw(&Text::new(label.clone(), (bx + bw + 10, y), font.clone()))
                .map_err(de)?;
        }
        Ok(())
    }
}

impl Figure for PolicyFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(de)?;
        let title = TextStyle::from((FONT, MAP_TITLE_FONT).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Center));
        root.draw(&Text::new(
            self.map.title,
            (self.width as i32 / 2, MAP_TITLE_HEIGHT / 2),
            title,
        ))
        .map_err(de)?;
        let layout = self.map.layout;
        for row in 0..layout.rows() {
            for col in 0..layout.cols() {
                self.draw_cell(root, row, col)?;
            }
        }
        let (gx, gy) = self.grid;
        let (gw, gh) = (self.cell * layout.cols() as i32, self.cell * layout.rows() as i32);
        // Cell borders only where they do not drown small cells.
        if self.cell >= 20 {
            let line = RGBColor(255, 255, 255).mix(0.5).stroke_width(1);
            for col in 1..layout.cols() as i32 {
                let x = gx + col * self.cell;
                root.draw(&PathElement::new(vec![(x, gy), (x, gy + gh)], line))
                    .map_err(de)?;
            }
            for row in 1..layout.rows() as i32 {
                let y = gy + row * self.cell;
                root.draw(&PathElement::new(vec![(gx, y), (gx + gw, y)], line))
                    .map_err(de)?;
            }
        }
        root.draw(&Rectangle::new(
            [(gx, gy), (gx + gw, gy + gh)],
            BLACK.stroke_width(1),
        ))
        .map_err(de)?;
        self.draw_colour_bar(root)
    }
}

/// Draws the value heat map with an arrow and `p` per cell.
pub fn write_policy_map(map: &PolicyMap<'_>, path: &Path, format: ImageFormat) -> Result<()> {
    let draw = || -> Result<()> {
        register_fonts()?;
        save(&PolicyFigure::plan(map)?, path, format)
    };
    draw().with_context(|| format!("cannot draw {}", path.display()))
}
