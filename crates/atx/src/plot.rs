//! Pictures: policy heat maps (`atx solve --svg/--png`) and learning-curve
//! panels (`atx figure8`), drawn with plotters and a bundled font so PNG
//! text needs no system font libraries.
//!
//! Every picture is drawn completely before anything appears at the
//! destination: SVG is rendered into memory, PNG into a temporary file next
//! to the destination, and the finished file is renamed into place. A failed
//! draw leaves the destination as it was.

use std::io::Write;
use std::path::Path;
use std::sync::OnceLock;

use action_transfer::gridworld::{CellKind, GridLayout};
use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Picture formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// Scalable vector graphics.
    Svg,
    /// Portable network graphics.
    Png,
}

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

/// The font family every text uses; the bundled DejaVu Sans is registered
/// under this name.
const FONT: &str = "sans-serif";

/// The bundled font.
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the bundled font with plotters, once.
fn register_fonts() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        bail!("the bundled font is not a valid TrueType font")
    }
}

/// Turns a plotters error into an `anyhow` one.
fn de<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    anyhow!("{e}")
}

/// Width and height in pixels of `text` at `size` px.
fn text_size(text: &str, size: f64) -> Result<(u32, u32)> {
    (FONT, size)
        .into_font()
        .box_size(text)
        .map_err(|e| anyhow!("cannot lay out text: {e:?}"))
}

/// A picture that can be drawn on any plotters backend.
trait Figure {
    /// Picture size in pixels.
    fn size(&self) -> (u32, u32);
    /// Draws the whole picture on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>;
}

/// Draws `figure` and moves the finished file to `path`.
fn save<F: Figure>(figure: &F, path: &Path, format: ImageFormat) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let size = figure.size();
    let mut builder = tempfile::Builder::new();
    builder.prefix(".atx-plot-");
    // Temporary files are private by default; the picture should get the
    // usual permissions (subject to the umask).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    match format {
        ImageFormat::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
                figure.draw(&root)?;
                root.present().map_err(de)?;
            }
            let mut tmp = builder.suffix(".svg").tempfile_in(dir)?;
            tmp.write_all(svg.as_bytes())?;
            tmp.flush()?;
            tmp.persist(path)?;
        }
        ImageFormat::Png => {
            // The encoder picks the format by extension, hence the suffix.
            let tmp = builder.suffix(".png").tempfile_in(dir)?;
            {
                let root = BitMapBackend::new(tmp.path(), size).into_drawing_area();
                figure.draw(&root)?;
                root.present().map_err(de)?;
            }
            tmp.persist(path)?;
        }
    }
    Ok(())
}

/// Perceptually uniform sequential colour map (matplotlib's viridis), `t` in `[0, 1]`.
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: u8, q: u8| (f64::from(p) + (f64::from(q) - f64::from(p)) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Black or white, whichever reads better on `c`.
fn contrast(c: RGBColor) -> RGBColor {
    let lum = 0.299 * f64::from(c.0) + 0.587 * f64::from(c.1) + 0.114 * f64::from(c.2);
    if lum > 140.0 { BLACK } else { WHITE }
}

/// About five round tick values inside `[lo, hi]`, labelled.
fn nice_ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    let span = hi - lo;
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|&s| s >= raw)
        .unwrap_or(10.0 * mag);
    let exp = step.log10().floor();
    let quarter = (step / 10f64.powf(exp) - 2.5).abs() < 1e-9;
    let decimals = (-exp).clamp(0.0, 8.0) as usize + usize::from(quarter && exp <= 0.0);
    let mut ticks = Vec::new();
    let mut k = (lo / step).ceil();
    while k * step <= hi + step * 1e-9 && ticks.len() < 50 {
        let v = k * step;
        let v = if v.abs() < step * 1e-9 { 0.0 } else { v };
        ticks.push((v, format!("{v:.decimals$}")));
        k += 1.0;
    }
    if ticks.len() < 2 {
        ticks = vec![(lo, format!("{lo:.3}")), (hi, format!("{hi:.3}"))];
    }
    ticks
}

/// `p` as in the paper's figures: ".55", "1", "0".
fn format_p(p: f64) -> String {
    if p >= 0.995 {
        "1".to_string()
    } else if p < 0.005 {
        "0".to_string()
    } else {
        format!("{p:.2}").trim_start_matches('0').to_string()
    }
}

const WALL: RGBColor = RGBColor(64, 64, 64);
const QUICKSAND: RGBColor = RGBColor(150, 100, 50);
const QUICKSAND_HATCH: RGBColor = RGBColor(105, 65, 28);
const GOAL: RGBColor = RGBColor(255, 255, 255);

/// Where everything of a policy map goes, in pixels.
struct PolicyFigure<'a> {
    map: &'a PolicyMap<'a>,
    width: u32,
    height: u32,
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
    fn plan(map: &'a PolicyMap<'a>) -> Result<Self> {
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

/// A curve's colour, the same in every panel: by the word "random" or else
/// by the name's first letter.
fn curve_colour(name: &str) -> RGBColor {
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
fn panel_ranges(panel: &Panel) -> ((f64, f64), (f64, f64)) {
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
fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> Option<f64> {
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
fn legend_position(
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

#[cfg(test)]
mod tests {
    use super::*;
    use action_transfer::gridworld::Map;

    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

    /// Width and height from a PNG's IHDR chunk.
    fn png_size(bytes: &[u8]) -> (u32, u32) {
        assert!(bytes.len() > 24, "PNG too short");
        assert_eq!(bytes[..8], PNG_SIGNATURE, "not a PNG");
        assert_eq!(&bytes[12..16], b"IHDR");
        let be = |r: std::ops::Range<usize>| u32::from_be_bytes(bytes[r].try_into().unwrap());
        (be(16..20), be(20..24))
    }

    fn layout(text: &str) -> GridLayout {
        GridLayout::new(&Map::parse(text, false).unwrap())
    }

    /// Values rising towards the goal; arrows cycling through all directions.
    fn policy(layout: &GridLayout) -> (Vec<f64>, Vec<Option<(usize, f64)>>) {
        let n = layout.n_states();
        let values = (0..n).map(|s| s as f64 * 0.3 - 1.0).collect();
        let actions = (0..n)
            .map(|s| match layout.kind_of(s) {
                CellKind::Empty => Some((s % 4, 0.55 + 0.1 * (s % 3) as f64)),
                _ => None,
            })
            .collect();
        (values, actions)
    }

    fn curve(name: &str, n: usize, scale: f64) -> Curve {
        let episodes: Vec<f64> = (0..n).map(|i| i as f64 * 10.0).collect();
        let mean: Vec<f64> = episodes
            .iter()
            .map(|e| scale * (1.0 - (-e / 300.0).exp()) - 1.0)
            .collect();
        Curve {
            name: name.to_string(),
            lower: mean.iter().map(|m| m - 0.1).collect(),
            upper: mean.iter().map(|m| m + 0.1).collect(),
            episodes,
            mean,
        }
    }

    fn panels(k: usize) -> Vec<Panel> {
        (0..k)
            .map(|i| Panel {
                title: format!("Panel {i}"),
                optimum: 1.2,
                optimum_label: "optimal".into(),
                curves: vec![
                    curve("F (full)", 200, 1.5),
                    curve("O (optimal)", 200, 2.1),
                    curve("T (regular transfer)", 200, 1.8),
                    curve("R (RTP)", 200, 2.0),
                    curve("random subset", 200, 1.2),
                ],
            })
            .collect()
    }

    /// Files in `dir` (to spot leftover temporary files).
    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn policy_map_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let grid = layout("..G\n.#~\n...\n");
        let (values, actions) = policy(&grid);
        let map = PolicyMap {
            layout: &grid,
            values: &values,
            actions: &actions,
            title: "tiny map: optimal values and policy",
        };
        let expected = PolicyFigure::plan(&map).unwrap().size();
        // 60 px cells, so at least 3 x 60 wide and tall.
        assert!(expected.0 >= 180 && expected.1 >= 180, "{expected:?}");

        let png = dir.path().join("map.png");
        write_policy_map(&map, &png, ImageFormat::Png).unwrap();
        assert_eq!(png_size(&std::fs::read(&png).unwrap()), expected);

        let svg = dir.path().join("map.svg");
        write_policy_map(&map, &svg, ImageFormat::Svg).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<svg"), "{}", &text[..40.min(text.len())]);
        assert!(text.contains("tiny map: optimal values and policy"));
        assert!(
            text.contains(">\nG\n<") || text.contains(">G<"),
            "goal label missing"
        );
        assert!(text.contains('~'), "quicksand label missing");
        assert!(text.contains(".55"), "p label missing");
        assert!(text.contains(&format!("width=\"{}\"", expected.0)));
        assert_eq!(
            entries(dir.path()),
            ["map.png", "map.svg"],
            "leftover temporary files"
        );

        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&png).unwrap().permissions().mode();
            assert_ne!(mode & 0o600, 0, "owner must be able to read the picture");
        }
    }

    #[test]
    fn policy_map_sizes_from_tiny_to_huge() {
        let dir = tempfile::tempdir().unwrap();
        let mut big = String::new();
        for r in 0..100 {
            let row: String = (0..100)
                .map(|c| if (r, c) == (0, 99) { 'G' } else { '.' })
                .collect();
            big.push_str(&row);
            big.push('\n');
        }
        for (name, text) in [("tiny", ".G\n"), ("big", big.as_str())] {
            let grid = layout(text);
            let (values, actions) = policy(&grid);
            let map = PolicyMap {
                layout: &grid,
                values: &values,
                actions: &actions,
                title: name,
            };
            let figure = PolicyFigure::plan(&map).unwrap();
            assert!(
                figure.width <= 1400 && figure.height <= 1100,
                "{name}: {:?}",
                figure.size()
            );
            let png = dir.path().join(format!("{name}.png"));
            write_policy_map(&map, &png, ImageFormat::Png).unwrap();
            assert_eq!(png_size(&std::fs::read(&png).unwrap()), figure.size(), "{name}");
        }
    }

    #[test]
    fn policy_map_rejects_bad_input_without_leaving_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let grid = layout("..G\n.#~\n...\n");
        let (values, actions) = policy(&grid);
        let path = dir.path().join("bad.png");
        let map = PolicyMap {
            layout: &grid,
            values: &values[1..],
            actions: &actions,
            title: "t",
        };
        let err = write_policy_map(&map, &path, ImageFormat::Png).unwrap_err();
        assert!(format!("{err:#}").contains("bad.png"), "{err:#}");
        assert!(!path.exists());
        assert!(entries(dir.path()).is_empty());
    }

    #[test]
    fn panels_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let four = panels(4);
        let png = dir.path().join("fig8.png");
        write_panels(&four, &png, ImageFormat::Png).unwrap();
        assert_eq!(png_size(&std::fs::read(&png).unwrap()), (1400, 1000));

        let svg = dir.path().join("fig8.svg");
        write_panels(&four, &svg, ImageFormat::Svg).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        for needle in [
            "Panel 0",
            "Panel 3",
            "F (full)",
            "O (optimal)",
            "T (regular transfer)",
            "R (RTP)",
            "random subset",
            "optimal",
            "episodes",
            "average state value",
        ] {
            assert!(text.contains(needle), "{needle} missing from the SVG");
        }
        assert_eq!(entries(dir.path()), ["fig8.png", "fig8.svg"]);

        // Odd counts: one panel is one column, three panels fill 2 x 2.
        let one = dir.path().join("one.png");
        write_panels(&panels(1), &one, ImageFormat::Png).unwrap();
        assert_eq!(png_size(&std::fs::read(&one).unwrap()), (700, 500));
        let three = dir.path().join("three.png");
        write_panels(&panels(3), &three, ImageFormat::Png).unwrap();
        assert_eq!(png_size(&std::fs::read(&three).unwrap()), (1400, 1000));
    }

    #[test]
    fn panels_reject_bad_input() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.svg");
        assert!(write_panels(&[], &path, ImageFormat::Svg).is_err());
        let empty = Panel {
            title: "empty".into(),
            optimum: 1.0,
            optimum_label: "optimal".into(),
            curves: vec![],
        };
        assert!(write_panels(&[empty], &path, ImageFormat::Svg).is_err());
        let mut ragged = curve("F (full)", 10, 1.0);
        ragged.upper.pop();
        let ragged = Panel {
            title: "ragged".into(),
            optimum: 1.0,
            optimum_label: "optimal".into(),
            curves: vec![ragged],
        };
        let err = write_panels(&[ragged], &path, ImageFormat::Png).unwrap_err();
        assert!(format!("{err:#}").contains("x.svg"), "{err:#}");
        assert!(entries(dir.path()).is_empty());
    }

    #[test]
    fn unwritable_paths_give_errors_and_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("plain-file");
        std::fs::write(&file, b"x").unwrap();
        let grid = layout("..G\n.#~\n...\n");
        let (values, actions) = policy(&grid);
        let map = PolicyMap {
            layout: &grid,
            values: &values,
            actions: &actions,
            title: "t",
        };
        for format in [ImageFormat::Png, ImageFormat::Svg] {
            let path = file.join("missing").join("out.png");
            let err = write_policy_map(&map, &path, format).unwrap_err();
            assert!(format!("{err:#}").contains("cannot draw"), "{err:#}");
            assert!(format!("{err:#}").contains("out.png"), "{err:#}");
            assert!(!path.exists());
            let err = write_panels(&panels(2), &path, format).unwrap_err();
            assert!(format!("{err:#}").contains("out.png"), "{err:#}");
            assert!(!path.exists());
        }
        assert_eq!(entries(dir.path()), ["plain-file"]);
        assert_eq!(std::fs::read(&file).unwrap(), b"x");
    }

    #[test]
    fn existing_pictures_are_replaced_whole() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fig.png");
        std::fs::write(&path, b"old").unwrap();
        write_panels(&panels(2), &path, ImageFormat::Png).unwrap();
        assert_eq!(png_size(&std::fs::read(&path).unwrap()), (1400, 500));
        // A failed draw keeps the previous picture.
        assert!(write_panels(&[], &path, ImageFormat::Png).is_err());
        assert_eq!(png_size(&std::fs::read(&path).unwrap()), (1400, 500));
        assert_eq!(entries(dir.path()), ["fig.png"]);
    }

    #[test]
    fn curve_colours_follow_the_name() {
        let names = [
            "F (full)",
            "O (optimal)",
            "T (regular transfer)",
            "R (RTP)",
            "random subset",
        ];
        let colours: Vec<RGBColor> = names.iter().map(|n| curve_colour(n)).collect();
        for i in 0..colours.len() {
            for j in i + 1..colours.len() {
                assert_ne!(colours[i], colours[j], "{} and {}", names[i], names[j]);
            }
        }
        assert_eq!(curve_colour("F"), curve_colour("F (full action set)"));
        assert_eq!(curve_colour("random"), curve_colour("Random subset (k=20)"));
        assert_eq!(curve_colour("R (RTP)"), curve_colour("RTP"));
    }

    /// Renders sample pictures into `$ATX_PLOT_SAMPLES` for eyeballing:
    /// `ATX_PLOT_SAMPLES=/tmp/plot-samples cargo test -p atx render_samples -- --ignored`.
    #[test]
    #[ignore = "writes sample pictures for a human to look at"]
    fn render_samples() {
        let Some(dir) = std::env::var_os("ATX_PLOT_SAMPLES") else {
            return;
        };
        let dir = Path::new(&dir);
        std::fs::create_dir_all(dir).unwrap();
        let text = "....#.....\n.##.#.~~..\n.#.....~..\n.#.###....\n......#.G.\n~~..#.#...\n....#...#.\n";
        let mut big = String::new();
        for r in 0..100 {
            let row: String = (0..100)
                .map(|c| match (r, c) {
                    (50, 50) => 'G',
                    (r, c) if (r * 7 + c * 3) % 23 == 0 => '#',
                    (r, c) if (r * 5 + c * 11) % 31 == 0 => '~',
                    _ => '.',
                })
                .collect();
            big.push_str(&row);
            big.push('\n');
        }
        for (name, text) in [("map", text), ("tiny", ".G\n"), ("big", big.as_str())] {
            let grid = layout(text);
            let goal = (0..grid.n_states())
                .find(|&s| grid.kind_of(s) == CellKind::Goal)
                .unwrap();
            let (gr, gc) = grid.cell_of(goal);
            let values: Vec<f64> = (0..grid.n_states())
                .map(|s| {
                    let (r, c) = grid.cell_of(s);
                    match grid.kind_of(s) {
                        CellKind::Goal => 10.0,
                        CellKind::Quicksand => -10.0,
                        _ => 9.0 * 0.9f64.powi((r.abs_diff(gr) + c.abs_diff(gc)) as i32) - 1.0,
                    }
                })
                .collect();
            // Point towards the goal: rows first (N/S), then columns (E/W).
            let actions: Vec<Option<(usize, f64)>> = (0..grid.n_states())
                .map(|s| {
                    let (r, c) = grid.cell_of(s);
                    (grid.kind_of(s) == CellKind::Empty).then(|| {
                        let d = if r > gr {
                            0
                        } else if r < gr {
                            1
                        } else if c < gc {
                            2
                        } else {
                            3
                        };
                        (d, [0.55, 0.7, 0.85, 1.0][(r + c) % 4])
                    })
                })
                .collect();
            let map = PolicyMap {
                layout: &grid,
                values: &values,
                actions: &actions,
                title: &format!("maps/{name}.txt: optimal values and policy"),
            };
            for (ext, format) in [("png", ImageFormat::Png), ("svg", ImageFormat::Svg)] {
                write_policy_map(&map, &dir.join(format!("{name}.{ext}")), format).unwrap();
            }
        }
        let mut four = Vec::new();
        for (i, title) in ["Task 1", "Task 2", "Task 3", "Task 4"].into_iter().enumerate() {
            let n = 300;
            let mk = |name: &str, rate: f64, top: f64, width: f64| {
                let episodes: Vec<f64> = (0..n).map(|k| k as f64 * 10.0).collect();
                let mean: Vec<f64> = episodes
                    .iter()
                    .enumerate()
                    .map(|(k, e)| top * (1.0 - (-e * rate).exp()) - 0.6 + 0.02 * ((k * 7 + i) as f64).sin())
                    .collect();
                let band: Vec<f64> = episodes
                    .iter()
                    .map(|e| width * (0.3 + (-e * rate).exp()))
                    .collect();
                Curve {
                    name: name.to_string(),
                    lower: mean.iter().zip(&band).map(|(m, b)| m - b).collect(),
                    upper: mean.iter().zip(&band).map(|(m, b)| m + b).collect(),
                    episodes,
                    mean,
                }
            };
            four.push(Panel {
                title: title.to_string(),
                optimum: 1.4,
                optimum_label: "optimal".into(),
                curves: vec![
                    mk("F (full)", 0.0006, 1.9, 0.08),
                    mk("O (optimal)", 0.004, 2.0, 0.05),
                    mk("T (regular transfer)", 0.002, 1.6, 0.07),
                    mk("R (RTP)", 0.0025, 1.95, 0.06),
                    mk("random subset", 0.002, 1.2, 0.1),
                ],
            });
        }
        for (ext, format) in [("png", ImageFormat::Png), ("svg", ImageFormat::Svg)] {
            write_panels(&four, &dir.join(format!("figure8.{ext}")), format).unwrap();
        }
    }

    #[test]
    fn helpers() {
        assert_eq!(format_p(0.55), ".55");
        assert_eq!(format_p(1.0), "1");
        assert_eq!(format_p(0.0), "0");
        let ticks = nice_ticks(-1.3, 2.7);
        assert!(ticks.len() >= 3 && ticks.len() <= 10, "{ticks:?}");
        assert!(ticks.iter().all(|(v, _)| (-1.3..=2.7).contains(v)));
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(interpolate(&[0.0, 10.0], &[1.0, 3.0], 5.0), Some(2.0));
        assert_eq!(interpolate(&[0.0, 10.0], &[1.0, 3.0], 11.0), None);
        // Rising curves leave the lower right corner free.
        let p = &panels(1)[0];
        let ranges = panel_ranges(p);
        assert!(ranges.1.0 < -1.0 && ranges.1.1 > 1.1);
        let pos = legend_position(p, ranges, (200.0, 130.0), (600.0, 400.0));
        assert!(
            matches!(pos, SeriesLabelPosition::LowerRight),
            "legend goes elsewhere"
        );
        // Falling curves end in the lower right, so the legend moves away.
        let mut falling = panels(1).remove(0);
        falling.optimum = -falling.optimum;
        for c in &mut falling.curves {
            for v in c.mean.iter_mut().chain(&mut c.lower).chain(&mut c.upper) {
                *v = -*v;
            }
            std::mem::swap(&mut c.lower, &mut c.upper);
        }
        let ranges = panel_ranges(&falling);
        let pos = legend_position(&falling, ranges, (200.0, 130.0), (600.0, 400.0));
        assert!(
            !matches!(pos, SeriesLabelPosition::LowerRight),
            "legend hides falling curves"
        );
    }
}
