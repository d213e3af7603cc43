//! Pictures: policy heat maps (`atx solve --svg/--png`) and learning-curve
//! panels (`atx figure8`), drawn with plotters and a bundled font so PNG
//! text needs no system font libraries. PNG text is laid out glyph by
//! glyph by a wrapper around the bitmap backend (plotters' own bitmap text
//! misplaces glyphs); SVG text is left to the viewer.
//!
//! Every picture is drawn completely before anything appears at the
//! destination: SVG is rendered into memory, PNG into a private temporary
//! file, and the finished bytes are written atomically like every other
//! output (`crate::io`). A failed draw leaves the destination as it was.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// Picture formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// Scalable vector graphics.
    Svg,
    /// Portable network graphics.
    Png,
}

mod heatmap;
mod panels;
mod policy_map;
#[cfg(test)]
mod tests;
mod text;

pub use heatmap::{CountMap, write_count_map};
pub use panels::{Curve, Panel, write_panels};
pub use policy_map::{PolicyMap, write_policy_map};

/// The font family every text uses; the bundled DejaVu Sans is registered
/// under this name.
const FONT: &str = "sans-serif";

/// The bundled font.
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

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

/// Draws `figure` completely, then writes it to `path` through
/// [`crate::io::write_output`] (so `-` is standard output, and links, modes
/// and non-regular files are treated as for every other output).
fn save<F: Figure>(figure: &F, path: &Path, format: ImageFormat) -> Result<()> {
    crate::io::check_output(path)?;
    let size = figure.size();
    let bytes = match format {
        ImageFormat::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
                figure.draw(&root)?;
                root.present().map_err(de)?;
            }
            svg.into_bytes()
        }
        ImageFormat::Png => {
            // The encoder writes a file and picks the format by extension:
            // draw into a private temporary file, then read it back.
            let tmp = tempfile::Builder::new()
                .prefix(".atx-plot-")
                .suffix(".png")
                .tempfile()
                .context("cannot create a temporary file")?;
            {
                let root = text::TextBackend::new(BitMapBackend::new(tmp.path(), size))?.into_drawing_area();
                figure.draw(&root)?;
                root.present().map_err(de)?;
            }
            std::fs::read(tmp.path()).context("cannot read the drawn picture back")?
        }
    };
    crate::io::write_output(path, &bytes)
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
