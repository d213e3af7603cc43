//! Learning-curve panels like the paper's Figure 8 (`atx figure8`).

use std::path::Path;

use anyhow::{Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::*;

/// One learning curve: mean with a 95% band.
pub struct Curve {
    /// Legend name; its first letter (or the word "random") picks the colour.
    pub name: String,
    /// Episode numbers (x), ascending.
    pub episodes: Vec<f64>,
    /// Mean average state value per episode.
    pub mean: Vec<f64>,
    /// Lower end of the 95% band.
    pub lower: Vec<f64>,
    /// Upper end of the 95% band.
    pub upper: Vec<f64>,
}

/// One panel: a title, the optimal average value (drawn as a horizontal line), curves.
pub struct Panel {
    /// Caption above the panel.
    pub title: String,
    /// The optimal average state value, drawn as a dashed line.
    pub optimum: f64,
    /// The dashed line's legend entry (e.g. "optimal").
    pub optimum_label: String,
    /// The learning curves.
    pub curves: Vec<Curve>,
}

/// A curve's colour, the same in every panel: by the word "random" or else
/// by the name's first letter.
pub(super) fn curve_colour(name: &str) -> RGBColor {
    const BLUE_: RGBColor = RGBColor(31, 119, 180);
    const ORANGE_: RGBColor = RGBColor(255, 127, 14);
    const GREEN_: RGBColor = RGBColor(44, 160, 44);
    const RED_: RGBColor = RGBColor(214, 39, 40);
    const PURPLE_: RGBColor = RGBColor(148, 103, 189);
    const OTHERS: [RGBColor; 5] = [
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    let name = name.trim();
    let first_word = name.split(|c: char| !c.is_alphanumeric()).next().unwrap_or("");
    if first_word.eq_ignore_ascii_case("random") {
        return PURPLE_;
    }
    match name.chars().next().map(|c| c.to_ascii_uppercase()) {
        Some('F') => BLUE_,
        Some('O') => GREEN_,
        Some('T') => ORANGE_,
        Some('R') => RED_,
        Some(c) => OTHERS[c as usize % OTHERS.len()],
        None => OTHERS[2],
    }
}

const PANEL_WIDTH: u32 = 700;
const PANEL_HEIGHT: u32 = 500;
const LEGEND_FONT: f64 = 15.0;
const LEGEND_MARGIN: u32 = 10;

struct PanelsFigure<'a> {
    panels: &'a [Panel],
    grid: (usize, usize),
}

impl<'a> PanelsFigure<'a> {
    fn plan(panels: &'a [Panel]) -> Result<Self> {
        if panels.is_empty() {
            bail!("there are no panels to draw");
        }
        for panel in panels {
            let t = &panel.title;
            if panel.curves.is_empty() {
                bail!("panel \"{t}\" has no curves");
            }
            if !panel.optimum.is_finite() {
                bail!("panel \"{t}\" has a non-finite optimum");
            }
            for c in &panel.curves {
                let n = c.episodes.len();
                if n == 0 {
                    bail!("curve \"{}\" in panel \"{t}\" has no points", c.name);
                }
                if c.mean.len() != n || c.lower.len() != n || c.upper.len() != n {
                    bail!(
                        "curve \"{}\" in panel \"{t}\" has {n} episodes but {} means, {} lower and {} upper bounds",
                        c.name,
                        c.mean.len(),
                        c.lower.len(),
                        c.upper.len()
                    );
                }
                let all = c.episodes.iter().chain(&c.mean).chain(&c.lower).chain(&c.upper);
                if all.into_iter().any(|v| !v.is_finite()) {
                    bail!("curve \"{}\" in panel \"{t}\" has non-finite numbers", c.name);
                }
            }
        }
        let cols = panels.len().min(2);
        Ok(Self {
            panels,
            grid: (panels.len().div_ceil(cols), cols),
        })
    }
}

impl Figure for PanelsFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (
            PANEL_WIDTH * self.grid.1 as u32,
            PANEL_HEIGHT * self.grid.0 as u32,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(de)?;
        for (panel, area) in self.panels.iter().zip(root.split_evenly(self.grid)) {
            draw_panel(panel, &area)?;
        }
        Ok(())
    }
}

/// The data ranges of a panel: x over all episodes, y over the optimum and
/// all bands, with a small margin.
pub(super) fn panel_ranges(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (panel.optimum, panel.optimum);
    for c in &panel.curves {
        for &e in &c.episodes {
            x = (x.0.min(e), x.1.max(e));
        }
        for &v in c.lower.iter().chain(&c.upper).chain(&c.mean) {
            y = (y.0.min(v), y.1.max(v));
        }
    }
    if x.1 - x.0 <= 0.0 {
        x = (x.0 - 0.5, x.1 + 0.5);
    }
    let span = y.1 - y.0;
    let span = if span > 1e-12 * y.0.abs().max(y.1.abs()) {
        span
    } else {
        y.0.abs().max(1.0) * 0.1
    };
    let pad = span * 0.05;
    (x, (y.0 - pad, y.1 + pad))
}

/// Linear interpolation of `ys` over ascending `xs` at `x`, or `None` outside.
pub(super) fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> Option<f64> {
    let (first, last) = (*xs.first()?, *xs.last()?);
    if x < first || x > last {
        return None;
    }
    let i = xs.partition_point(|&e| e < x);
    if i == 0 {
        return Some(ys[0]);
    }
    if i >= xs.len() {
        return ys.last().copied();
    }
    let (xa, xb) = (xs[i - 1], xs[i]);
    let f = if xb > xa { (x - xa) / (xb - xa) } else { 1.0 };
    Some(ys[i - 1] + (ys[i] - ys[i - 1]) * f)
}

/// The legend corner that hides least of the curves. `legend` is the
/// legend's size and `plot` the plotting area's, in pixels.
pub(super) fn legend_position(
    panel: &Panel,
    (x_range, y_range): ((f64, f64), (f64, f64)),
    legend: (f64, f64),
    plot: (f64, f64),
) -> SeriesLabelPosition {
    use SeriesLabelPosition::*;
    // Box sizes and the 5 px offset plotters uses, as fractions of the plot;
    // y fractions count from the bottom.
    let (w, h) = ((legend.0 / plot.0).min(1.0), (legend.1 / plot.1).min(1.0));
    let (mx, my) = (5.0 / plot.0, 5.0 / plot.1);
    let left = (mx, mx + w);
    let right = (1.0 - mx - w, 1.0 - mx);
    let centre_x = (0.5 - w / 2.0, 0.5 + w / 2.0);
    let low = (my, my + h);
    let high = (1.0 - my - h, 1.0 - my);
    let middle = (0.5 - h / 2.0, 0.5 + h / 2.0);
    let candidates = [
        (LowerRight, right, low),
        (UpperLeft, left, high),
        (LowerLeft, left, low),
        (UpperRight, right, high),
        (MiddleRight, right, middle),
        (MiddleLeft, left, middle),
        (LowerMiddle, centre_x, low),
        (UpperMiddle, centre_x, high),
    ];
    let fy = |v: f64| (v - y_range.0) / (y_range.1 - y_range.0);
    let samples = 40;
    let mut best: Option<(usize, SeriesLabelPosition)> = None;
    for (pos, (xa, xb), (ya, yb)) in candidates {
        let mut score = 0;
        let opt = fy(panel.optimum);
        if opt >= ya && opt <= yb {
            score += 2 * (samples + 1);
        }
        for k in 0..=samples {
            let fx = xa + (xb - xa) * f64::from(k as u32) / f64::from(samples as u32);
            let x = x_range.0 + fx * (x_range.1 - x_range.0);
            for c in &panel.curves {
                let (Some(lo), Some(hi), Some(m)) = (
                    interpolate(&c.episodes, &c.lower, x),
                    interpolate(&c.episodes, &c.upper, x),
                    interpolate(&c.episodes, &c.mean, x),
                ) else {
                    continue;
                };
                let (lo, hi) = (fy(lo.min(hi)), fy(lo.max(hi)));
                if lo <= yb && hi >= ya {
                    score += 1;
                }
                let m = fy(m);
                if m >= ya && m <= yb {
                    score += 2;
                }
            }
        }
        if best.as_ref().is_none_or(|(b, _)| score < *b) {
            best = Some((score, pos));
        }
    }
    best.map_or(LowerRight, |(_, p)| p)
}

fn draw_panel<DB: DrawingBackend>(panel: &Panel, area: &DrawingArea<DB, Shift>) -> Result<()> {
    let ranges = panel_ranges(panel);
    let ((x0, x1), (y0, y1)) = ranges;
    // Episode counts are whole numbers; show decimals only for short ranges.
    let x_decimals = match x1 - x0 {
        s if s >= 20.0 => 0,
        s if s >= 2.0 => 1,
        _ => 2,
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 20))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("episodes")
        .y_desc("average state value")
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(210, 210, 210))
        .x_labels(8)
        .x_label_formatter(&|v: &f64| format!("{v:.x_decimals$}"))
        .y_labels(8)
        .draw()
        .map_err(de)?;

    // Bands first, so every line stays visible on top of all bands.
    for c in &panel.curves {
        let colour = curve_colour(&c.name);
        let outline: Vec<(f64, f64)> = c
            .episodes
            .iter()
            .zip(&c.upper)
            .map(|(&x, &y)| (x, y))
            .chain(c.episodes.iter().zip(&c.lower).rev().map(|(&x, &y)| (x, y)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(outline, colour.mix(0.2).filled())))
            .map_err(de)?;
    }
    let dashed = BLACK.stroke_width(2);
    chart
        .draw_series(DashedLineSeries::new(
            vec![(x0, panel.optimum), (x1, panel.optimum)],
            10,
            6,
            dashed,
        ))
        .map_err(de)?
        .label(panel.optimum_label.as_str())
        .legend(move |(x, y)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (8, 0)], dashed)
                + PathElement::new(vec![(13, 0), (21, 0)], dashed)
        });
    for c in &panel.curves {
        let colour = curve_colour(&c.name);
        let points = c.episodes.iter().zip(&c.mean).map(|(&x, &y)| (x, y));
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(de)?
            .label(c.name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 21, y)], colour.stroke_width(3)));
    }

    // Where the legend hides least.
    let mut text_w = text_size(&panel.optimum_label, LEGEND_FONT)?.0;
    for c in &panel.curves {
        text_w = text_w.max(text_size(&c.name, LEGEND_FONT)?.0);
    }
    let entries = panel.curves.len() + 1;
    let legend_w = f64::from(text_w) + 30.0 + 2.0 * f64::from(LEGEND_MARGIN);
    let legend_h = entries as f64 * LEGEND_FONT * 1.25 + 2.0 * f64::from(LEGEND_MARGIN);
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let position = legend_position(
        panel,
        ranges,
        (legend_w, legend_h),
        (f64::from(pw), f64::from(ph)),
    );
    chart
        .configure_series_labels()
        .position(position)
        .margin(LEGEND_MARGIN)
        .label_font((FONT, LEGEND_FONT))
        .background_style(WHITE.mix(0.88))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(de)?;
    Ok(())
}

/// Draws the panels in a grid of two columns (four panels -> 2 x 2).
pub fn write_panels(panels: &[Panel], path: &Path, format: ImageFormat) -> Result<()> {
    let draw = || -> Result<()> {
        register_fonts()?;
        save(&PanelsFigure::plan(panels)?, path, format)
    };
    draw().with_context(|| format!("cannot draw {}", path.display()))
}
