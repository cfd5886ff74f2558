//! The default hypothesis scorer: the box rendered alone, a robust
//! per-pixel log-likelihood-ratio surrogate summed over its footprint.

use std::cell::RefCell;
use std::marker::PhantomData;

use depth_render::{NO_SURFACE, Rasterizer, Shape};
use nalgebra::Isometry3;

use crate::grid::{Grid, check_frame};
use crate::segment::learnt_background;
use crate::{DetectConfig, DetectError, Frame, Scorer, check_sizes};

thread_local! {
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// A default [`Scorer`]: renders the box alone with depth_render's CPU
/// rasteriser (on the frame downsampled to at most
/// [`DetectConfig::max_pixels`]) and sums, over its footprint, a bounded
/// per-pixel log-likelihood ratio of "this box" against
/// "background/outlier". With `e = observed − rendered` and `σ` the depth
/// noise at that depth, `g = exp(−e²/2σ²)`:
///
/// - observed behind the box (`e > 0`, the box would hide it): `2g − 1`,
///   from +1 (fits) to −1 (seen through);
/// - observed in front (`e < 0`, an occluder): `g − (1 − g)·p`, down to
///   −`p` with `p` = [`DetectConfig::occlusion_penalty`] (a hidden box is
///   possible, but not free);
/// - no reading, or a pixel `explained` by another object: 0;
/// - a background pixel: 0 where it matches the box, −1 elsewhere.
///
/// The sum is in units of grid pixels; higher is better, and a box that
/// explains nothing scores ≤ 0.
///
/// Background pixels are those of [`Frame::background`] (within
/// [`DetectConfig::background_tolerance`]); inside [`crate::detect`]
/// without one, those of the RANSAC planes it removed. A standalone scorer
/// of a frame without a learnt background knows none.
pub struct DepthScorer<'a> {
    raster: Rasterizer,
    depth: Vec<f32>,
    explained: Vec<bool>,
    background: Vec<bool>,
    shapes: Vec<Shape>,
    noise: f64,
    occlusion_penalty: f64,
    _frame: PhantomData<&'a [f32]>,
}

impl<'a> DepthScorer<'a> {
    /// A scorer of the boxes `sizes` (full edge lengths, metres) against
    /// `frame`, with the default [`DetectConfig`]. Errors on a malformed
    /// frame or size.
    pub fn new(frame: &Frame<'a>, sizes: &[[f64; 3]]) -> Result<Self, DetectError> {
        Self::with_config(frame, sizes, &DetectConfig::default())
    }

    /// [`DepthScorer::new`] with the resolution, noise and penalty of `config`.
    pub fn with_config(
        frame: &Frame<'a>,
        sizes: &[[f64; 3]],
        config: &DetectConfig,
    ) -> Result<Self, DetectError> {
        check_frame(frame)?;
        check_sizes(sizes)?;
        config.validate()?;
        let grid = Grid::new(frame, config.max_pixels);
        let background = match &grid.background {
            Some(b) => learnt_background(&grid, config, b),
            None => Vec::new(),
        };
        Self::from_grid(grid, sizes, config, background)
    }

    pub(crate) fn from_grid(
        grid: Grid,
        sizes: &[[f64; 3]],
        config: &DetectConfig,
        background: Vec<bool>,
    ) -> Result<Self, DetectError> {
        let raster = Rasterizer::new(&grid.camera).map_err(DetectError::Render)?;
        Ok(DepthScorer {
            raster,
            depth: grid.depth,
            explained: grid.explained,
            background,
            shapes: sizes.iter().map(|&size| Shape::Box { size }).collect(),
            noise: config.depth_noise,
            occlusion_penalty: config.occlusion_penalty,
            _frame: PhantomData,
        })
    }
}

impl Scorer for DepthScorer<'_> {
    fn score(&self, object: usize, pose: &Isometry3<f64>) -> f64 {
        let Some(shape) = self.shapes.get(object) else {
            return f64::NEG_INFINITY;
        };
        let Some(rect) = self.raster.footprint(shape, pose) else {
            return 0.0;
        };
        let w = self.raster.camera().width as usize;
        let n = self.depth.len();
        SCRATCH.with(|s| {
            let mut buf = s.borrow_mut();
            if buf.len() != n {
                buf.clear();
                buf.resize(n, NO_SURFACE);
            }
            self.raster.clear(rect, &mut buf);
            self.raster.draw_box(shape, pose, rect, &mut buf);
            let mut total = 0.0;
            for row in rect.y0 as usize..=rect.y1 as usize {
                for col in rect.x0 as usize..=rect.x1 as usize {
                    let i = row * w + col;
                    let r = buf[i];
                    if !r.is_finite() {
                        continue;
                    }
                    let d = self.depth[i];
                    if !d.is_finite() || self.explained[i] {
                        continue;
                    }
                    let r = r as f64;
                    let e = d as f64 - r;
                    let sigma = self.noise * r.max(0.5).powi(2);
                    let x = e / sigma;
                    // exp(−x²/2) < 3e-4 beyond 4σ: taken as 0 (saves the exp).
                    let g = if x.abs() < 4.0 {
                        (-0.5 * x * x).exp()
                    } else {
                        0.0
                    };
                    total += if self.background.get(i).copied().unwrap_or(false) {
                        if e.abs() < 3.0 * sigma { 0.0 } else { -1.0 }
                    } else if e >= 0.0 {
                        2.0 * g - 1.0
                    } else {
                        g - (1.0 - g) * self.occlusion_penalty
                    };
                }
            }
            total
        })
    }
}
