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
//! Counting the work: the test runs only at dot pixels (about one pixel in
//! `dot_cell²`, ~34 k of a 640×480 frame). Summed-area tables of the valid
//! disparities, the valid pixels and the valid dots give each window's mean
//! and valid-dot count in O(1); the agreement test then visits only the
//! window's dots (about `window² / dot_cell²` = 9), found through a per-row
//! "next dot" index. So a frame costs three O(pixels) table passes plus
//! ~10 operations per dot, instead of 2 × 81 per dot.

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
    sat_sum: Vec<f64>,
    /// Valid pixels (low 32 bits) and valid dots (high 32 bits), packed.
    sat_counts: Vec<u64>,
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
            sat_sum: Vec::new(),
            sat_counts: Vec::new(),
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
        self.tables(disp, dots.is_dot(), w, h);
        accepted.clear();
        let n_dots = dots.window_dots();
        for &p in dots.dot_list() {
            let p = p as usize;
            if disp[p].is_finite() && self.accept(disp, dots, p % w, p / w, n_dots[p]) {
                accepted.push(p as u32);
            }
        }
        // Fill: nearest accepted dot within the radius, first on ties.
        source.fill(NO_SOURCE);
        let fill_invalid = self.cfg.fill_invalid;
        self.fill_weight.clear();
        self.fill_weight.resize(w * h, f32::NEG_INFINITY);
        let fr = self.cfg.fill_radius_px as usize;
        let offsets: Vec<(isize, f32)> = self
            .fill
            .iter()
            .map(|&(dx, dy, wt)| (dy * w as isize + dx, wt))
            .collect();
        for &a in accepted.iter() {
            let (ax, ay) = ((a as usize % w) as isize, (a as usize / w) as isize);
            let (ux, uy) = (ax as usize, ay as usize);
            if ux >= fr && uy >= fr && ux + fr < w && uy + fr < h {
                // Interior: no bounds to check.
                for &(off, wt) in &offsets {
                    let q = (a as isize + off) as usize;
                    if self.fill_weight[q] < wt && (fill_invalid || disp[q].is_finite()) {
                        self.fill_weight[q] = wt;
                        source[q] = a;
                    }
                }
                continue;
            }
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

    /// Summed-area tables (one extra leading row and column of zeros) of
    /// the valid disparities, the valid pixels and the valid dots.
    fn tables(&mut self, disp: &[f32], is_dot: &[bool], w: usize, h: usize) {
        let n = (w + 1) * (h + 1);
        self.sat_sum.clear();
        self.sat_sum.resize(n, 0.0);
        self.sat_counts.clear();
        self.sat_counts.resize(n, 0);
        for y in 0..h {
            let (mut s, mut c) = (0.0f64, 0u64);
            let row = &disp[y * w..(y + 1) * w];
            let drow = &is_dot[y * w..(y + 1) * w];
            let (above, here) = (y * (w + 1), (y + 1) * (w + 1));
            for x in 0..w {
                let ok = row[x].is_finite();
                s += if ok { row[x] as f64 } else { 0.0 };
                c += ok as u64 | (((ok && drow[x]) as u64) << 32);
                self.sat_sum[here + x + 1] = self.sat_sum[above + x + 1] + s;
                self.sat_counts[here + x + 1] = self.sat_counts[above + x + 1] + c;
            }
        }
    }

    fn accept(&self, disp: &[f32], dots: &DotPattern, x: usize, y: usize, n_dots: u16) -> bool {
        let (w, h, r) = (dots.width(), dots.height(), dots.radius());
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
        let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
        let need = self.cfg.min_fraction * n_dots as f64;
        let ws = w + 1;
        let (a, b, c, d) = (y0 * ws + x0, y0 * ws + x1, y1 * ws + x0, y1 * ws + x1);
        let t = &self.sat_counts;
        let counts = t[d] + t[a] - t[b] - t[c];
        let (n_valid, valid_dots) = (counts & 0xffff_ffff, counts >> 32);
        if valid_dots as f64 <= need {
            return false;
        }
        let sum = self.sat_sum[d] + self.sat_sum[a] - self.sat_sum[b] - self.sat_sum[c];
        let mean = (sum / n_valid as f64) as f32;
        let inlier = self.cfg.inlier_px as f32;
        let side = 2 * r + 1;
        let next_dot = dots.next_dot();
        let mut agree = 0u32;
        for yy in y0..y1 {
            let wrow = (yy + r - y) * side + r;
            let mut xx = next_dot[yy * w + x0] as usize;
            while xx < x1 {
                let dv = disp[yy * w + xx];
                if dv.is_finite() {
                    agree += (((dv - mean).abs() * self.weights[wrow + xx - x]) < inlier) as u32;
                }
                xx = if xx + 1 < w {
                    next_dot[yy * w + xx + 1] as usize
                } else {
                    w
                };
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
