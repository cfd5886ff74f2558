//! The plots' drawing backend: plotters' in-memory bitmap backend with the
//! text drawn from the embedded DejaVu Sans by `ab_glyph`.
//!
//! plotters' own `ab_glyph` text path places every glyph at a whole pixel
//! and without its left side bearing, which spaces letters unevenly, and
//! scales glyphs by the font's line height rather than its em. This backend
//! lays text out and rasterises it itself, with the metrics plotters uses
//! for system fonts (an em of `size / 1.24` pixels, the baseline 0.76 em
//! below the top of the text box), so text keeps the size and placement the
//! plots were designed with, and positions glyphs with sub-pixel accuracy.
//! (plotters still sizes legend boxes from its own estimate, the
//! registered font at line-height scale, which gives their labels about
//! 6 % more room than they take.)

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use plotters::prelude::{BitMapBackend, DrawingBackend};
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

/// The error type of [`PlotBackend`]: the bitmap backend's.
type BackendError = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

/// Pixels per em of text of plotters size `size` (plotters' convention for
/// system fonts).
fn em_px(size: f64) -> f32 {
    (size / 1.24) as f32
}

/// [`BitMapBackend`] over an RGB buffer, drawing all text (every family and
/// style) with one font.
pub struct PlotBackend<'a> {
    inner: BitMapBackend<'a>,
    font: &'static FontRef<'static>,
}

impl<'a> PlotBackend<'a> {
    /// Draws into `buf`, an RGB image of `size` pixels, with text in `font`.
    pub fn with_buffer(
        buf: &'a mut [u8],
        size: (u32, u32),
        font: &'static FontRef<'static>,
    ) -> Self {
        Self {
            inner: BitMapBackend::with_buffer(buf, size),
            font,
        }
    }

    /// The scale of the backend's font for an em of `em` pixels.
    fn scale(&self, em: f32) -> PxScale {
        let units_per_em = self.font.units_per_em().unwrap_or(2048.0);
        PxScale::from(em * self.font.height_unscaled() / units_per_em)
    }

    /// The pen position (x, from 0) of every glyph of `text` at `scale`, and
    /// the advance of the whole text.
    fn layout(&self, text: &str, scale: PxScale) -> (Vec<(ab_glyph::GlyphId, f32)>, f32) {
        let font = self.font.as_scaled(scale);
        let mut x = 0f32;
        let mut prev = None;
        let mut glyphs = Vec::with_capacity(text.len());
        for c in text.chars() {
            let id = font.glyph_id(c);
            if let Some(p) = prev {
                x += font.kern(p, id);
            }
            glyphs.push((id, x));
            x += font.h_advance(id);
            prev = Some(id);
        }
        (glyphs, x)
    }

    /// Width and height in pixels of the box of `text` at plotters size
    /// `size`, unrotated.
    fn text_box(&self, text: &str, size: f64) -> (i32, i32) {
        let em = em_px(size);
        let (_, width) = self.layout(text, self.scale(em));
        (width as i32, em as i32)
    }
}

impl DrawingBackend for PlotBackend<'_> {
    type ErrorType = BackendError;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.fill_polygon(vert, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<TStyle: BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), DrawingErrorKind<BackendError>> {
        let (w, h) = self.text_box(text, style.size());
        Ok((w.max(0) as u32, h.max(0) as u32))
    }

    /// Lays `text` out as plotters' default text drawing does (anchor, then
    /// rotation about `pos`), with the glyphs of the backend's font.
    fn draw_text<TStyle: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let em = em_px(style.size());
        let scale = self.scale(em);
        let (glyphs, width) = self.layout(text, scale);
        let (width, height) = (width as i32, em as i32);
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
        let baseline = em - (0.24 * em).trunc();
        let transform = style.transform();
        let (w, h) = self.get_size();
        for (id, x) in glyphs {
            let glyph = id.with_scale_and_position(scale, point(x, baseline));
            let Some(outline) = self.font.outline_glyph(glyph) else {
                continue;
            };
            let min = outline.px_bounds().min;
            let (x0, y0) = (min.x as i32 + dx, min.y as i32 + dy);
            let mut pixels = Vec::new();
            outline.draw(|gx, gy, coverage| {
                if coverage > 0.0 {
                    pixels.push((x0 + gx as i32, y0 + gy as i32, coverage.min(1.0)));
                }
            });
            for (px, py, coverage) in pixels {
                let (px, py) = transform.transform(px, py);
                let (px, py) = (pos.0 + px, pos.1 + py);
                if px >= 0 && py >= 0 && px < w as i32 && py < h as i32 {
                    self.inner.draw_pixel(
                        (px, py),
                        BackendColor {
                            alpha: color.alpha * f64::from(coverage),
                            rgb: color.rgb,
                        },
                    )?;
                }
            }
        }
        Ok(())
    }
}
