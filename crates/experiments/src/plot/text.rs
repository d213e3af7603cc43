//! Text in PNG pictures, laid out glyph by glyph with `ab_glyph`.
//!
//! plotters' own bitmap text drawing places each glyph's outline at the pen
//! position without its left side bearing, and truncates the pen to a whole
//! pixel per glyph, so letters are unevenly spaced ("op tim al").
//! [`TextBackend`] wraps a backend and draws the bundled font's text itself:
//! the pen advances in fractions of a pixel by each glyph's advance and the
//! pair's kerning, each outline is rasterised at its own pixel bounds (its
//! bearing included, at its sub-pixel offset), and the coverage of the whole
//! string is blended once with the text colour. The text box is anchored and
//! rotated exactly as plotters' default `draw_text` does, from the same
//! layout box plotters measures, so the layout of a picture does not change.
//! Everything else is forwarded to the wrapped backend unchanged.

use ab_glyph::{Font, FontRef, Glyph, ScaleFont, point};
use anyhow::{Result, anyhow};
use plotters::prelude::*;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind};

use super::{FONT, FONT_BYTES};

/// A drawing backend that draws text in the bundled font with correct
/// glyph placement, and forwards everything else to `inner`.
pub(super) struct TextBackend<B> {
    /// The backend that receives every pixel and every other primitive.
    inner: B,
    /// The bundled font, parsed.
    font: FontRef<'static>,
}

impl<B: DrawingBackend> TextBackend<B> {
    /// Wraps `inner`.
    pub(super) fn new(inner: B) -> Result<Self> {
        let font = FontRef::try_from_slice(FONT_BYTES)
            .map_err(|_| anyhow!("the bundled font is not a valid TrueType font"))?;
        Ok(Self { inner, font })
    }
}

/// The ink of a laid-out string: per-pixel coverage in `[0, 1]` over a
/// rectangle of the text's own frame, whose x origin is the pen's start
/// and whose y origin is the top of plotters' layout box.
#[derive(Debug, Clone, PartialEq)]
struct Coverage {
    /// Left column of the rectangle.
    x0: i32,
    /// Top row of the rectangle.
    y0: i32,
    /// Width of the rectangle in pixels.
    width: usize,
    /// Coverage, row by row (`width` a row).
    alpha: Vec<f32>,
}

impl Coverage {
    /// The covered pixels: `(x, y, coverage)` with coverage above zero.
    fn pixels(&self) -> impl Iterator<Item = (i32, i32, f32)> + '_ {
        self.alpha
            .iter()
            .enumerate()
            .filter(|(_, a)| **a > 0.0)
            .map(|(i, &a)| {
                let (col, row) = (i % self.width, i / self.width);
                (self.x0 + col as i32, self.y0 + row as i32, a)
            })
    }
}

/// The baseline's row in the text frame for `size` px text, one for the
/// whole string. plotters puts a glyph's top at `size / 2` plus its top
/// offset, truncated toward zero, which for every glyph reaching above
/// that line (all letters and digits) puts the baseline at `size / 2`
/// rounded up to a whole row.
fn baseline(size: f64) -> f32 {
    (size as f32 / 2.0).ceil()
}

/// Lays `text` out in `font` at `size` px (the pen from 0, advancing by
/// each glyph's advance plus the pair's kerning, as plotters measures the
/// layout box) and rasterises it: each glyph at its sub-pixel pen position,
/// overlapping coverage added and capped at full.
fn rasterise(font: &FontRef<'_>, size: f64, text: &str) -> Coverage {
    let scaled = font.as_scaled(size as f32);
    let base = baseline(size);
    let mut pen = 0f32;
    let mut prev = None;
    let mut outlines = Vec::new();
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = prev {
            pen += scaled.kern(p, id);
        }
        prev = Some(id);
        let glyph: Glyph = id.with_scale_and_position(scaled.scale(), point(pen, base));
        if let Some(outline) = scaled.outline_glyph(glyph) {
            outlines.push(outline);
        }
        pen += scaled.h_advance(id);
    }
    let Some(first) = outlines.first() else {
        return Coverage {
            x0: 0,
            y0: 0,
            width: 0,
            alpha: Vec::new(),
        };
    };
    let mut bounds = first.px_bounds();
    for o in &outlines {
        let b = o.px_bounds();
        bounds.min.x = bounds.min.x.min(b.min.x);
        bounds.min.y = bounds.min.y.min(b.min.y);
        bounds.max.x = bounds.max.x.max(b.max.x);
        bounds.max.y = bounds.max.y.max(b.max.y);
    }
    let (x0, y0) = (bounds.min.x as i32, bounds.min.y as i32);
    let width = (bounds.max.x as i32 - x0).max(0) as usize;
    let height = (bounds.max.y as i32 - y0).max(0) as usize;
    let mut alpha = vec![0f32; width * height];
    for o in &outlines {
        let b = o.px_bounds();
        let (ox, oy) = ((b.min.x as i32 - x0) as usize, (b.min.y as i32 - y0) as usize);
        o.draw(|x, y, c| {
            let i = (oy + y as usize) * width + ox + x as usize;
            alpha[i] = (alpha[i] + c).min(1.0);
        });
    }
    Coverage { x0, y0, width, alpha }
}

impl<B: DrawingBackend> DrawingBackend for TextBackend<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.fill_polygon(vert, style)
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        self.inner.estimate_text_size(text, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.blit_bitmap(pos, size, src)
    }

    /// The bundled font's text, laid out by [`rasterise`] and placed as
    /// plotters' default `draw_text` places its own: the layout box moved by
    /// the anchor, then the font's transform (rotation) applied about
    /// `pos`. Text in any other family is left to the wrapped backend.
    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        if style.family().as_str() != FONT {
            return self.inner.draw_text(text, style, pos);
        }
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let ((min_x, min_y), (max_x, max_y)) = style
            .layout_box(text)
            .map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
        let (width, height) = (max_x - min_x, max_y - min_y);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let trans = style.transform();
        let (w, h) = self.get_size();
        let ink = rasterise(&self.font, style.size(), text);
        for (x, y, a) in ink.pixels() {
            let (x, y) = trans.transform(x + dx - min_x, y + dy - min_y);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && x < w as i32 && y >= 0 && y < h as i32 {
                let alpha = color.alpha * f64::from(a);
                self.inner.draw_pixel(
                    (x, y),
                    BackendColor {
                        alpha,
                        rgb: color.rgb,
                    },
                )?;
            }
        }
        Ok(())
    }
}
