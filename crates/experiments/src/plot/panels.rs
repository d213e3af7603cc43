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

/// One panel: a title, the optimal average value (drawn as a horizontal
/// line), curves. It is drawn twice: over the whole value range, and below
/// that zoomed on the top of the range, where the curves
/// near the optimum differ.
pub struct Panel {
    /// Caption above the panel.
    pub title: String,
    /// The optimal average state value, drawn as a dashed line, or `None`
    /// where no optimum is known (no line is drawn).
    pub optimum: Option<f64>,
    /// The dashed line's legend entry (e.g. "optimal"); unused without an
    /// optimum.
    pub optimum_label: String,
    /// What the curves' values are, the y axis's label (e.g. "average
    /// state value").
    pub value_label: String,
    /// The learning curves.
    pub curves: Vec<Curve>,
}

/// A curve's colour, the same in every panel: by the word "random", by a
/// re-admitting curve's `T+` or `R+`, or else by the name's first letter.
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
    if name.starts_with("T+") {
        return OTHERS[0];
    }
    if name.starts_with("R+") {
        return OTHERS[1];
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
/// Height of a panel's main plot (the whole value range).
const MAIN_HEIGHT: u32 = 470;
/// Height of a panel's zoom below it (the top of the value range).
const ZOOM_HEIGHT: u32 = 290;
const PANEL_HEIGHT: u32 = MAIN_HEIGHT + ZOOM_HEIGHT;
const LEGEND_FONT: f64 = 15.0;
const LEGEND_MARGIN: u32 = 10;
/// Room right of the plotting area, so that the last x label (centred on
/// the right edge) is not cut off.
const RIGHT_MARGIN: u32 = 34;
/// The zoom frames the curves that end in this top share of the value range.
const ZOOM_TOP: f64 = 0.3;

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
            if panel.optimum.is_some_and(|o| !o.is_finite()) {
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

/// The data ranges of a panel: x over all episodes, y over the optimum (if
/// any) and all bands, with a small margin.
pub(super) fn panel_ranges(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = panel
        .optimum
        .map_or((f64::INFINITY, f64::NEG_INFINITY), |o| (o, o));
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

/// The y range of a panel's zoom, inside the main range `(y0, y1)`: from the
/// lowest end (band included) of the curves that end in the top
/// `ZOOM_TOP` of the main range, or the optimum if lower, up to the highest
/// value drawn, with a small margin. When no curve ends there, the top
/// `ZOOM_TOP` of the main range itself.
pub(super) fn zoom_range(panel: &Panel, (y0, y1): (f64, f64)) -> (f64, f64) {
    let top = y1 - ZOOM_TOP * (y1 - y0);
    let mut hi = panel.optimum.unwrap_or(f64::NEG_INFINITY);
    let mut lo = f64::INFINITY;
    for c in &panel.curves {
        for &v in c.upper.iter().chain(&c.mean) {
            hi = hi.max(v);
        }
        if let (Some(&m), Some(&l)) = (c.mean.last(), c.lower.last())
            && m >= top
        {
            lo = lo.min(m.min(l));
        }
    }
    if !lo.is_finite() {
        return (top, y1);
    }
    let lo = panel.optimum.map_or(lo, |o| lo.min(o));
    let span = hi - lo;
    if span <= 1e-9 * hi.abs().max(lo.abs()).max(1.0) {
        return (top, y1);
    }
    ((lo - 0.3 * span).max(y0), (hi + 0.06 * span).min(y1))
}

/// A point of a chart, `(x, y)`.
type Point = (f64, f64);

/// The part of the segment `a`-`b` inside the strip `lo <= y <= hi`, with
/// the parameters (0 at `a`, 1 at `b`) where it starts and ends, or `None`.
fn clip_segment(a: Point, b: Point, (lo, hi): (f64, f64)) -> Option<(Point, Point, f64, f64)> {
    let dy = b.1 - a.1;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    // Liang-Barsky: p t <= q for each of y >= lo and y <= hi.
    for (p, q) in [(-dy, a.1 - lo), (dy, hi - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else if p < 0.0 {
            t0 = t0.max(q / p);
        } else {
            t1 = t1.min(q / p);
        }
    }
    if t0 > t1 {
        return None;
    }
    // The ends themselves where the segment is not cut, exactly.
    let at = |t: f64| {
        if t <= 0.0 {
            a
        } else if t >= 1.0 {
            b
        } else {
            (a.0 + t * (b.0 - a.0), a.1 + t * dy)
        }
    };
    Some((at(t0), at(t1), t0, t1))
}

/// The pieces of a polyline inside the strip `lo <= y <= hi`.
pub(super) fn clip_polyline(points: &[(f64, f64)], strip: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let mut pieces = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    if let [only] = points
        && (strip.0..=strip.1).contains(&only.1)
    {
        return vec![vec![*only]];
    }
    for w in points.windows(2) {
        match clip_segment(w[0], w[1], strip) {
            Some((a, b, t0, t1)) => {
                if t0 > 0.0 || current.is_empty() {
                    if !current.is_empty() {
                        pieces.push(std::mem::take(&mut current));
                    }
                    current.push(a);
                }
                current.push(b);
                if t1 < 1.0 {
                    pieces.push(std::mem::take(&mut current));
                }
            }
            None => {
                if !current.is_empty() {
                    pieces.push(std::mem::take(&mut current));
                }
            }
        }
    }
    if !current.is_empty() {
        pieces.push(current);
    }
    pieces
}

/// A polygon cut to the strip `lo <= y <= hi` (Sutherland-Hodgman against
/// its two edges). Parts outside that touch the strip only along an edge
/// leave zero-area slivers, which fill nothing.
pub(super) fn clip_polygon(polygon: &[(f64, f64)], (lo, hi): (f64, f64)) -> Vec<(f64, f64)> {
    let cut = |points: Vec<(f64, f64)>, edge: f64, inside: &dyn Fn(f64) -> bool| {
        let mut out = Vec::with_capacity(points.len() + 4);
        for (i, &a) in points.iter().enumerate() {
            let b = points[(i + 1) % points.len()];
            if inside(a.1) {
                out.push(a);
            }
            if inside(a.1) != inside(b.1) {
                let t = (edge - a.1) / (b.1 - a.1);
                out.push((a.0 + t * (b.0 - a.0), edge));
            }
        }
        out
    };
    let above = cut(polygon.to_vec(), lo, &|y| y >= lo);
    cut(above, hi, &|y| y <= hi)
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
        if let Some(opt) = panel.optimum.map(fy)
            && opt >= ya
            && opt <= yb
        {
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

/// One panel: the whole value range above, with the zoom's window shaded,
/// and the zoom on the top of the range below.
fn draw_panel<DB: DrawingBackend>(panel: &Panel, area: &DrawingArea<DB, Shift>) -> Result<()> {
    let ranges = panel_ranges(panel);
    let zoom = zoom_range(panel, ranges.1);
    let (main_area, zoom_area) = area.split_vertically(MAIN_HEIGHT);
    draw_chart(panel, &main_area, ranges, Some(zoom), true)?;
    draw_chart(panel, &zoom_area, (ranges.0, zoom), None, false)
}

/// One chart of a panel over `(x_range, y_range)`: the caption and legend
/// if `main`, and `window` (a y range) shaded across the chart if given.
fn draw_chart<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, Shift>,
    ranges: ((f64, f64), (f64, f64)),
    window: Option<(f64, f64)>,
    main: bool,
) -> Result<()> {
    let ((x0, x1), (y0, y1)) = ranges;
    // Episode counts are whole numbers; show decimals only for short ranges.
    let x_decimals = match x1 - x0 {
        s if s >= 20.0 => 0,
        s if s >= 2.0 => 1,
        _ => 2,
    };
    // Enough decimals on the y axis to tell its ticks apart.
    let y_decimals = match y1 - y0 {
        s if s >= 5.0 => 1,
        s if s >= 0.2 => 2,
        s if s >= 0.02 => 3,
        _ => 4,
    };
    let mut builder = ChartBuilder::on(area);
    if main {
        builder.caption(&panel.title, (FONT, 20));
    }
    let mut chart = builder
        .margin(14)
        .margin_right(RIGHT_MARGIN)
        .x_label_area_size(if main { 30 } else { 48 })
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(de)?;
    let x_format = |v: &f64| format!("{v:.x_decimals$}");
    let y_format = |v: &f64| format!("{v:.y_decimals$}");
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(if main {
        panel.value_label.as_str()
    } else {
        "zoom: top of the range"
    })
    .label_style((FONT, 14))
    .axis_desc_style((FONT, 16))
    .light_line_style(RGBColor(238, 238, 238))
    .bold_line_style(RGBColor(210, 210, 210))
    .x_labels(8)
    .x_label_formatter(&x_format)
    .y_labels(if main { 8 } else { 6 })
    .y_label_formatter(&y_format);
    if !main {
        mesh.x_desc("episodes");
    }
    mesh.draw().map_err(de)?;

    if let Some((lo, hi)) = window {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x0, lo), (x1, hi)],
                RGBColor(120, 120, 120).mix(0.10).filled(),
            )))
            .map_err(de)?;
    }
    // Plotters squashes what lies outside the chart onto its edge, so bands
    // and lines are cut to the y range first (a no-op on the main chart).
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
        let outline = clip_polygon(&outline, (y0, y1));
        if outline.len() >= 3 {
            chart
                .draw_series(std::iter::once(Polygon::new(outline, colour.mix(0.2).filled())))
                .map_err(de)?;
        }
    }
    if let Some(optimum) = panel.optimum {
        let dashed = BLACK.stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, optimum), (x1, optimum)],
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
    }
    for c in &panel.curves {
        let colour = curve_colour(&c.name);
        let points: Vec<(f64, f64)> = c.episodes.iter().zip(&c.mean).map(|(&x, &y)| (x, y)).collect();
        let mut pieces = clip_polyline(&points, (y0, y1)).into_iter();
        // The first piece carries the legend entry (an empty one if the
        // curve never enters the range).
        chart
            .draw_series(LineSeries::new(
                pieces.next().unwrap_or_default(),
                colour.stroke_width(2),
            ))
            .map_err(de)?
            .label(c.name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 21, y)], colour.stroke_width(3)));
        for piece in pieces {
            chart
                .draw_series(LineSeries::new(piece, colour.stroke_width(2)))
                .map_err(de)?;
        }
    }
    if !main {
        return Ok(());
    }

    // Where the legend hides least.
    let mut text_w = match panel.optimum {
        Some(_) => text_size(&panel.optimum_label, LEGEND_FONT)?.0,
        None => 0,
    };
    for c in &panel.curves {
        text_w = text_w.max(text_size(&c.name, LEGEND_FONT)?.0);
    }
    let entries = panel.curves.len() + usize::from(panel.optimum.is_some());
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

/// Draws the panels in a grid of two columns (four panels -> 2 x 2), each
/// with its zoom on the top of the value range below it.
pub fn write_panels(panels: &[Panel], path: &Path, format: ImageFormat) -> Result<()> {
    let draw = || -> Result<()> {
        register_fonts()?;
        save(&PanelsFigure::plan(panels)?, path, format)
    };
    draw().with_context(|| format!("cannot draw {}", path.display()))
}
