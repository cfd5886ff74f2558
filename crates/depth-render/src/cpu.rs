//! The CPU backend: hypotheses rendered as independent tiles in parallel
//! with rayon, each with the single-hypothesis [`Rasterizer`].

use std::cell::RefCell;

use rayon::prelude::*;

use crate::NO_SURFACE;
use crate::batch::{BackendInfo, BatchRenderer, check_batch};
use crate::camera::Camera;
use crate::error::RenderError;
use crate::pose::RenderPose;
use crate::raster::Rasterizer;
use crate::rect::PixelRect;
use crate::scene::Shape;

/// Largest image side the CPU backend accepts.
pub const CPU_MAX_DIMENSION: u32 = 32768;
/// Largest image (pixels) the CPU backend accepts.
pub const CPU_MAX_PIXELS: usize = 1 << 28;

/// Renders `n = out.len() / (width·height)` hypotheses into `out`
/// (hypothesis-major, each a row-major `width × height` tile): hypothesis
/// `h` draws `shapes[i]` at `poses[h · shapes.len() + i]`. Parallel over
/// tiles (rayon); allocation-free.
pub fn render_batch<P: RenderPose>(
    camera: &Camera,
    shapes: &[Shape],
    poses: &[P],
    out: &mut [f32],
) -> Result<(), RenderError> {
    check_cpu_size(camera)?;
    check_batch(camera, shapes, poses.len(), out.len())?;
    let r = Rasterizer::new(camera)?;
    let tile = camera.pixel_count();
    let n_obj = shapes.len();
    let full = r.full_rect();
    out.par_chunks_mut(tile).enumerate().for_each(|(h, t)| {
        render_tile(&r, shapes, &poses[h * n_obj..(h + 1) * n_obj], full, t);
    });
    Ok(())
}

/// Tiles up to this many pixels are rendered in a per-thread scratch tile
/// (cache-resident) and then streamed to the output with non-temporal
/// stores, which halves the memory traffic of large batches (no
/// read-for-ownership of the output).
const SCRATCH_MAX_PIXELS: usize = 1 << 17;

thread_local! {
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// Renders one hypothesis into its tile `t` (cleared first).
fn render_tile<P: RenderPose>(
    r: &Rasterizer,
    shapes: &[Shape],
    poses: &[P],
    full: PixelRect,
    t: &mut [f32],
) {
    let draw = |buf: &mut [f32]| {
        buf.fill(NO_SURFACE);
        for (s, p) in shapes.iter().zip(poses) {
            r.draw_box(s, p, full, buf);
        }
    };
    if t.len() > SCRATCH_MAX_PIXELS {
        draw(t);
        return;
    }
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut scratch) => {
            if scratch.len() < t.len() {
                scratch.resize(t.len(), 0.0);
            }
            let s = &mut scratch[..t.len()];
            draw(s);
            stream_copy(t, s);
        }
        Err(_) => draw(t),
    });
}

/// `dst.copy_from_slice(src)` with non-temporal stores where available.
fn stream_copy(dst: &mut [f32], src: &[f32]) {
    assert_eq!(dst.len(), src.len());
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_loadu_ps, _mm_sfence, _mm_stream_ps};
        let head = dst.as_ptr().align_offset(16).min(dst.len());
        dst[..head].copy_from_slice(&src[..head]);
        let body = (dst.len() - head) / 4 * 4;
        let (d, s) = (&mut dst[head..head + body], &src[head..head + body]);
        for (dc, sc) in d.chunks_exact_mut(4).zip(s.chunks_exact(4)) {
            // SAFETY: SSE is part of the x86_64 baseline; `dc` is 4 f32 at
            // a 16-byte aligned address (head alignment, steps of 16 bytes)
            // and `sc` is 4 readable f32 (unaligned load).
            unsafe { _mm_stream_ps(dc.as_mut_ptr(), _mm_loadu_ps(sc.as_ptr())) };
        }
        dst[head + body..].copy_from_slice(&src[head + body..]);
        // SAFETY: a store fence; makes the streamed stores visible before
        // the tile is handed back to other threads.
        unsafe { _mm_sfence() };
    }
    #[cfg(not(target_arch = "x86_64"))]
    dst.copy_from_slice(src);
}

/// Checks that `camera` fits the CPU backend's size limits.
pub fn check_cpu_size(camera: &Camera) -> Result<(), RenderError> {
    camera.validate()?;
    for (field, v) in [
        ("camera.width", camera.width),
        ("camera.height", camera.height),
    ] {
        if v > CPU_MAX_DIMENSION {
            return Err(RenderError::invalid(
                field,
                format!("{v} exceeds the cpu backend's maximum image side {CPU_MAX_DIMENSION}"),
            ));
        }
    }
    if camera.pixel_count() > CPU_MAX_PIXELS {
        return Err(RenderError::invalid(
            "camera",
            format!(
                "{}×{} exceeds the cpu backend's maximum of {CPU_MAX_PIXELS} pixels",
                camera.width, camera.height
            ),
        ));
    }
    Ok(())
}

/// The CPU backend as a [`BatchRenderer`].
#[derive(Debug, Default)]
pub struct CpuRenderer {
    pub(crate) note: Option<String>,
}

impl CpuRenderer {
    /// A CPU renderer.
    pub fn new() -> CpuRenderer {
        CpuRenderer::default()
    }
}

impl BatchRenderer for CpuRenderer {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            note: self.note.clone(),
            ..BackendInfo::cpu()
        }
    }

    fn max_dimension(&self) -> u32 {
        CPU_MAX_DIMENSION
    }

    fn render_batch<P: RenderPose>(
        &mut self,
        camera: &Camera,
        shapes: &[Shape],
        poses: &[P],
        out: &mut [f32],
    ) -> Result<(), RenderError> {
        render_batch(camera, shapes, poses, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `stream_copy` (on x86_64 its SSE path: an unaligned head, 16-byte
    /// aligned non-temporal stores, a tail) gives exactly what the plain
    /// copy of the other targets gives, for every length up to 40 and
    /// every alignment of the destination, with bit patterns a float copy
    /// could alter (NaN payloads, signalling NaNs, −0, subnormals), and
    /// writes nothing outside the destination.
    #[test]
    fn stream_copy_equals_the_plain_copy_bit_for_bit() {
        let specials = [
            0x7fc0_0001u32, // quiet NaN with a payload
            0x7f80_0001,    // signalling NaN
            0xffff_ffff,    // negative NaN, all payload bits
            0x8000_0000,    // −0
            0x0000_0001,    // smallest subnormal
            0x7f80_0000,    // ∞ (no surface)
            0xff80_0000,    // −∞
            0x0000_0000,    // 0
        ];
        let src: Vec<f32> = (0..1100u32)
            .map(|i| match i % 11 {
                k @ 0..=7 => f32::from_bits(specials[k as usize] ^ ((i / 11) & 0x3)),
                _ => 0.5 + i as f32 * 0.001,
            })
            .collect();
        const SENTINEL: u32 = 0x5a5a_5a5a;
        let lens = (0..=40).chain([63, 64, 65, 1000, 1093]);
        for len in lens {
            for off in 0..4 {
                for from in [0, 3] {
                    let s = &src[from..from + len];
                    let mut plain = vec![f32::from_bits(SENTINEL); len + 8];
                    plain[off..off + len].copy_from_slice(s);
                    let mut streamed = vec![f32::from_bits(SENTINEL); len + 8];
                    stream_copy(&mut streamed[off..off + len], s);
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(
                        bits(&streamed),
                        bits(&plain),
                        "len {len}, offset {off}, from {from}"
                    );
                }
            }
        }
    }
}
