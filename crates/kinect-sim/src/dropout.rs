//! Edge and thin-structure dropout: the authors' correlation-window rule
//! over the dot pattern, and their fill of the pixels between dots.
//!
//! A pixel with a dot and a valid disparity keeps its reading only if
//! 1. more than `min_fraction` of the dots in its window have a valid
//!    disparity, and
//! 2. more than `min_fraction` of the dots in its window are valid *and*
//!    agree with the window's mean disparity (over all its valid pixels):
//!    `|d − mean| · w < inlier_px`, with the distance weight
//!    `w = 1 / (1.2²·(dx² + dy²))` (1 at the centre).
//!
//! (The published code gives weight 1 to the whole central row and column —
//! its condition reads `dx ≠ 0 && dy ≠ 0` — which looks like a slip; we
//! follow the stated distance weighting.)
//!
//! Every other pixel with a valid disparity then takes the reading of the
//! nearest accepted dot within `fill_radius_px` (weight `1/(1 + r²)`, first
//! in row-major order on ties), or none. (The authors also fill pixels
//! without a valid disparity; `fill_invalid` switches that on.) This is what eats depth edges and small structures
//! and gives the blocky look of real frames.
//!
//! Counting the work: the dot test runs only at dot pixels (about one pixel
//! in `dot_cell²`). A window whose disparities are all valid and span less
//! than `inlier_px` passes at once (every weighted deviation is below
//! `max − min`); the span comes from a horizontal running min/max and a
//! vertical scan at the dot. Only the remaining windows, near edges or on
//! slanted surfaces, do the full 2 × window² pass.

use crate::config::DropoutConfig;
use crate::dots::DotPattern;

/// Marker for "no source": the pixel has no reading.
pub const NO_SOURCE: u32 = u32::MAX;

/// The window rule and fill, with their precomputed weights and reusable
/// buffers.
#[derive(Debug, Clone)]
pub struct Dropout {
    cfg: DropoutConfig,
    weights: Vec<f32>,
    fill: Vec<(isize, isize, f32)>,
    hmin: Vec<f32>,
    hmax: Vec<f32>,
    pad: Vec<f32>,
    fill_weight: Vec<f32>,
}

impl Dropout {
    /// Precomputes the window and fill weights of a (validated) config.
    pub fn new(cfg: DropoutConfig) -> Self {
        let r = (cfg.window / 2) as isize;
        let mut weights = Vec::with_capacity(cfg.window as usize * cfg.window as usize);
        for dy in -r..=r {
            for dx in -r..=r {
                let q = (dx * dx + dy * dy) as f32;
                weights.push(if q == 0.0 { 1.0 } else { 1.0 / (1.44 * q) });
            }
        }
        let fr = cfg.fill_radius_px.floor() as isize;
        let mut fill = Vec::new();
        for dy in -fr..=fr {
            for dx in -fr..=fr {
                let q = (dx * dx + dy * dy) as f64;
                if q.sqrt() < cfg.fill_radius_px || q == 0.0 {
                    fill.push((dx, dy, (1.0 / (1.0 + q)) as f32));
                }
            }
        }
        Dropout {
            cfg,
            weights,
            fill,
            hmin: Vec::new(),
            hmax: Vec::new(),
            pad: Vec::new(),
            fill_weight: Vec::new(),
        }
    }

    /// Runs the window test on `disp` (pixels of disparity, row-major,
    /// `+∞` = no valid disparity) over `dots`. Pushes the accepted dot
    /// pixels to `accepted` (row-major order) and writes, for every pixel,
    /// the index of the accepted dot it takes its reading from (or
    /// [`NO_SOURCE`]) into `source`.
    pub fn run(
        &mut self,
        disp: &[f32],
        dots: &DotPattern,
        accepted: &mut Vec<u32>,
        source: &mut [u32],
    ) {
        let (w, h) = (dots.width(), dots.height());
        assert_eq!(disp.len(), w * h, "disparity size");
        assert_eq!(source.len(), w * h, "source size");
        self.row_extrema(disp, w, h, dots.radius());
        accepted.clear();
        let is_dot = dots.is_dot();
        let n_dots = dots.window_dots();
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                if is_dot[p] && disp[p].is_finite() && self.accept(disp, dots, x, y, n_dots[p]) {
                    accepted.push(p as u32);
                }
            }
        }
        // Fill: nearest accepted dot within the radius, first on ties.
        source.fill(NO_SOURCE);
        let fill_invalid = self.cfg.fill_invalid;
        self.fill_weight.clear();
        self.fill_weight.resize(w * h, f32::NEG_INFINITY);
        for &a in accepted.iter() {
            let (ax, ay) = ((a as usize % w) as isize, (a as usize / w) as isize);
            for &(dx, dy, wt) in &self.fill {
                let (x, y) = (ax + dx, ay + dy);
                if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
                    continue;
                }
                let q = y as usize * w + x as usize;
                if self.fill_weight[q] < wt && (fill_invalid || disp[q].is_finite()) {
                    self.fill_weight[q] = wt;
                    source[q] = a;
                }
            }
        }
    }

    /// Horizontal running min and max over the window width, clipped at the
    /// border (the padding is neutral: +∞ for min, −∞ for max).
    fn row_extrema(&mut self, disp: &[f32], w: usize, h: usize, r: usize) {
        self.hmin.resize(w * h, 0.0);
        self.hmax.resize(w * h, 0.0);
        self.pad.resize(w + 2 * r, 0.0);
        for y in 0..h {
            let row = &disp[y * w..(y + 1) * w];
            let pad = &mut self.pad;
            // min
            pad[..r].fill(f32::INFINITY);
            pad[r + w..].fill(f32::INFINITY);
            pad[r..r + w].copy_from_slice(row);
            let out = &mut self.hmin[y * w..(y + 1) * w];
            out.copy_from_slice(&pad[..w]);
            for k in 1..=2 * r {
                for (o, &v) in out.iter_mut().zip(&pad[k..k + w]) {
                    *o = if v < *o { v } else { *o };
                }
            }
            // max
            pad[..r].fill(f32::NEG_INFINITY);
            pad[r + w..].fill(f32::NEG_INFINITY);
            let out = &mut self.hmax[y * w..(y + 1) * w];
            out.copy_from_slice(&pad[..w]);
            for k in 1..=2 * r {
                for (o, &v) in out.iter_mut().zip(&pad[k..k + w]) {
                    *o = if v > *o { v } else { *o };
                }
            }
        }
    }

    fn accept(&self, disp: &[f32], dots: &DotPattern, x: usize, y: usize, n_dots: u16) -> bool {
        let (w, h, r) = (dots.width(), dots.height(), dots.radius());
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
        let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
        let inlier = self.cfg.inlier_px as f32;
        let need = self.cfg.min_fraction * n_dots as f64;
        // Fast path: all valid and a span below the inlier distance.
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for yy in y0..y1 {
            lo = lo.min(self.hmin[yy * w + x]);
            hi = hi.max(self.hmax[yy * w + x]);
        }
        if hi.is_finite() && hi - lo < inlier {
            return n_dots as f64 > need;
        }
        // Full rule.
        let is_dot = dots.is_dot();
        let (mut sum, mut n_valid, mut valid_dots) = (0.0f64, 0u32, 0u32);
        for yy in y0..y1 {
            let row = &disp[yy * w + x0..yy * w + x1];
            let drow = &is_dot[yy * w + x0..yy * w + x1];
            for (&d, &dot) in row.iter().zip(drow) {
                if d.is_finite() {
                    sum += d as f64;
                    n_valid += 1;
                    valid_dots += dot as u32;
                }
            }
        }
        if valid_dots as f64 <= need {
            return false;
        }
        let mean = (sum / n_valid as f64) as f32;
        let side = 2 * r + 1;
        let mut agree = 0u32;
        for yy in y0..y1 {
            let wrow = (yy + r - y) * side;
            for xx in x0..x1 {
                let q = yy * w + xx;
                let d = disp[q];
                if is_dot[q] && d.is_finite() {
                    let wt = self.weights[wrow + xx + r - x];
                    agree += (((d - mean).abs() * wt) < inlier) as u32;
                }
            }
        }
        agree as f64 > need
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(disp: &[f32], w: u32, h: u32) -> (Vec<u32>, Vec<u32>) {
        let cfg = DropoutConfig::default();
        let dots = DotPattern::new(w, h, cfg.dot_cell, cfg.window, cfg.pattern_seed);
        let mut dr = Dropout::new(cfg);
        let mut acc = Vec::new();
        let mut src = vec![0; (w * h) as usize];
        dr.run(disp, &dots, &mut acc, &mut src);
        (acc, src)
    }

    #[test]
    fn flat_surface_keeps_almost_everything() {
        let (w, h) = (120u32, 90u32);
        let disp = vec![29.0f32; (w * h) as usize];
        let (_, src) = run(&disp, w, h);
        let holes = src.iter().filter(|&&s| s == NO_SOURCE).count();
        assert!(holes * 200 < src.len(), "{holes} holes");
    }

    #[test]
    fn step_edge_makes_a_hole_band_and_isolated_pixels_vanish() {
        let (w, h) = (120u32, 90u32);
        let mut disp = vec![29.0f32; (w * h) as usize];
        for y in 0..h as usize {
            for x in 60..w as usize {
                disp[y * w as usize + x] = 43.5;
            }
        }
        // One isolated valid pixel inside an invalid region.
        for y in 0..20usize {
            for x in 0..20usize {
                disp[y * w as usize + x] = f32::INFINITY;
            }
        }
        disp[10 * w as usize + 10] = 30.0;
        let (_, src) = run(&disp, w, h);
        let row = 45 * w as usize;
        let holes: Vec<usize> = (0..w as usize)
            .filter(|&x| src[row + x] == NO_SOURCE)
            .collect();
        assert!(!holes.is_empty(), "an edge must lose readings");
        assert!(holes.iter().all(|&x| (54..66).contains(&x)), "{holes:?}");
        for y in 6..15usize {
            for x in 6..15usize {
                assert_eq!(src[y * w as usize + x], NO_SOURCE, "({x},{y})");
            }
        }
        // Readings never cross the edge: a pixel takes a dot of its side.
        for x in 0..w as usize {
            let s = src[row + x];
            if s != NO_SOURCE {
                let sx = s as usize % w as usize;
                assert_eq!(sx < 60, x < 60, "pixel {x} from dot {sx}");
            }
        }
    }
}
