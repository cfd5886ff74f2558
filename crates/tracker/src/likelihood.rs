//! The robust per-pixel depth likelihood with Rao-Blackwellised occlusion.
//!
//! Published defaults (the authors' tracker, see
//! `shared/notes/reference-implementation.md`), for observed depth `y` and
//! rendered depth `d` (metres):
//!
//! - σ(y) = 0.003 + 0.00142478·y²;
//! - a uniform tail of weight w = 0.01 on [0, 6 m];
//! - visible: `p_v = w/6 + (1−w)·N(y; d, σ)`;
//! - occluded by an unmodelled occluder whose depth is exponential with
//!   λ = ln 2 / 1 m truncated to [0, d], convolved with the Gaussian:
//!   `p_o = w/6 + (1−w)·λ·exp(½λ(2d − 2y + λσ²))·erfc(−(d − y + λσ²)/(√2σ)) / (2(e^{λd} − 1))`
//!   (`1 + erf(x)` written as `erfc(−x)`, which does not cancel);
//! - nothing rendered: `p_∞ = w/6 + (1−w)·λ·exp(½λ(−2y + λσ²))`.
//!
//! A pixel where the hypothesis renders something and `y` is valid adds
//! `ln[(p_v·(1−o) + p_o·o) / p_∞]` to the particle's log-likelihood, where
//! `o` is that particle's occlusion probability at the pixel; after a frame,
//! `o ← p_o·o / (p_v·(1−o) + p_o·o)`.
//!
//! [`PixelModel`] holds the parameters and the exact f64 formulas (the
//! reference). [`FrameTerms`] is the fast path: per frame it precomputes
//! every pixel's `y`-dependent constants, so that one term costs one `exp`,
//! one fast `ln` and lookups in fine `erfc` and normaliser tables, in f32. A unit test bounds
//! its difference from the exact formula.

use std::f64::consts::{LN_2, PI, SQRT_2};

use crate::process::ParamError;

/// Parameters of the pixel likelihood.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelModel {
    /// Constant part of σ(y), metres (published: 0.003).
    pub sigma_const: f64,
    /// Quadratic part of σ(y), per metre (published: 0.00142478).
    pub sigma_quad: f64,
    /// Weight of the uniform tail (published: 0.01).
    pub tail_weight: f64,
    /// Upper end of the uniform tail and of valid observations, metres
    /// (published: 6).
    pub max_depth: f64,
    /// Rate of the exponential occluder-depth law, per metre (published:
    /// ln 2).
    pub occluder_rate: f64,
}

impl Default for PixelModel {
    fn default() -> Self {
        PixelModel {
            sigma_const: 0.003,
            sigma_quad: 0.001_424_78,
            tail_weight: 0.01,
            max_depth: 6.0,
            occluder_rate: LN_2,
        }
    }
}

impl PixelModel {
    /// Checks the parameters are finite and in range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |field, v: f64, what: &str| ParamError {
            field,
            reason: format!("must be {what}, got {v}"),
        };
        if !(self.sigma_const.is_finite() && self.sigma_const > 0.0) {
            return Err(bad("likelihood.sigma_const", self.sigma_const, "> 0"));
        }
        if !(self.sigma_quad.is_finite() && self.sigma_quad >= 0.0) {
            return Err(bad("likelihood.sigma_quad", self.sigma_quad, "≥ 0"));
        }
        if !(self.tail_weight > 0.0 && self.tail_weight < 1.0) {
            return Err(bad("likelihood.tail_weight", self.tail_weight, "in (0, 1)"));
        }
        if !(self.max_depth.is_finite() && self.max_depth > 0.0) {
            return Err(bad("likelihood.max_depth", self.max_depth, "> 0"));
        }
        if !(self.occluder_rate.is_finite() && self.occluder_rate > 0.0) {
            return Err(bad("likelihood.occluder_rate", self.occluder_rate, "> 0"));
        }
        Ok(())
    }

    /// Whether an observed depth takes part: finite, > 0 and ≤ max_depth.
    pub fn is_valid_observation(&self, y: f64) -> bool {
        y.is_finite() && y > 0.0 && y <= self.max_depth
    }

    /// σ(y), metres.
    pub fn sigma(&self, y: f64) -> f64 {
        self.sigma_const + self.sigma_quad * y * y
    }

    fn tail(&self) -> f64 {
        self.tail_weight / self.max_depth
    }

    /// Density of `y` when the rendered surface at `d` is visible.
    pub fn p_visible(&self, y: f64, d: f64) -> f64 {
        let s = self.sigma(y);
        let u = (y - d) / s;
        self.tail() + (1.0 - self.tail_weight) * (-0.5 * u * u).exp() / ((2.0 * PI).sqrt() * s)
    }

    /// Density of `y` when the rendered surface at `d` is occluded.
    pub fn p_occluded(&self, y: f64, d: f64) -> f64 {
        let s = self.sigma(y);
        let l = self.occluder_rate;
        let x = (d - y + l * s * s) / (SQRT_2 * s);
        let core = l * (0.5 * l * (2.0 * d - 2.0 * y + l * s * s)).exp() * libm::erfc(-x)
            / (2.0 * (l * d).exp_m1());
        self.tail() + (1.0 - self.tail_weight) * core
    }

    /// Density of `y` when nothing is rendered.
    pub fn p_nothing(&self, y: f64) -> f64 {
        let s = self.sigma(y);
        let l = self.occluder_rate;
        self.tail() + (1.0 - self.tail_weight) * l * (0.5 * l * (-2.0 * y + l * s * s)).exp()
    }

    /// The exact log term `ln[(p_v(1−o) + p_o·o)/p_∞]` (0 for an invalid
    /// observation or an empty render).
    pub fn log_term(&self, y: f64, d: f64, o: f64) -> f64 {
        if !(self.is_valid_observation(y) && d.is_finite() && d > 0.0) {
            return 0.0;
        }
        let pv = self.p_visible(y, d);
        let po = self.p_occluded(y, d);
        ((pv * (1.0 - o) + po * o) / self.p_nothing(y)).ln()
    }

    /// The exact occlusion posterior `p_o·o / (p_v(1−o) + p_o·o)` (`o`
    /// unchanged for an invalid observation or an empty render).
    pub fn occlusion_posterior(&self, y: f64, d: f64, o: f64) -> f64 {
        if !(self.is_valid_observation(y) && d.is_finite() && d > 0.0) {
            return o;
        }
        let pv = self.p_visible(y, d);
        let po = self.p_occluded(y, d);
        po * o / (pv * (1.0 - o) + po * o)
    }
}

/// `erfc` on a fine grid, linearly interpolated; exact limits outside.
#[derive(Debug, Clone)]
struct ErfcTable {
    values: Vec<f32>,
}

const ERFC_RANGE: f32 = 6.0;
const ERFC_STEPS_PER_UNIT: f32 = 256.0;

impl ErfcTable {
    fn new() -> Self {
        let n = (2.0 * ERFC_RANGE * ERFC_STEPS_PER_UNIT) as usize + 2;
        let values = (0..n)
            .map(|i| libm::erfc(i as f64 / ERFC_STEPS_PER_UNIT as f64 - ERFC_RANGE as f64) as f32)
            .collect();
        ErfcTable { values }
    }

    #[inline(always)]
    fn eval(&self, x: f32) -> f32 {
        let t = (x + ERFC_RANGE) * ERFC_STEPS_PER_UNIT;
        if t <= 0.0 {
            return 2.0;
        }
        let i = t as usize;
        if i + 1 >= self.values.len() {
            return 0.0;
        }
        let f = t - i as f32;
        let a = self.values[i];
        let b = self.values[i + 1];
        a + (b - a) * f
    }
}

/// `1 / (1 − e^{−λd})` on a grid of rendered depths, linearly
/// interpolated; exact below [`NORM_TABLE_MIN`] and beyond the table.
#[derive(Debug, Clone)]
struct NormTable {
    rate: f32,
    values: Vec<f32>,
}

/// Below this depth (metres) the normaliser is computed exactly (it is
/// steep there).
const NORM_TABLE_MIN: f32 = 0.25;
const NORM_TABLE_MAX: f32 = 12.0;
const NORM_STEPS_PER_METRE: f32 = 256.0;

impl NormTable {
    fn new(rate: f64) -> Self {
        let n = ((NORM_TABLE_MAX - NORM_TABLE_MIN) * NORM_STEPS_PER_METRE) as usize + 2;
        let values = (0..n)
            .map(|i| {
                let d = NORM_TABLE_MIN as f64 + i as f64 / NORM_STEPS_PER_METRE as f64;
                (1.0 / -(-rate * d).exp_m1()) as f32
            })
            .collect();
        NormTable {
            rate: rate as f32,
            values,
        }
    }

    #[inline(always)]
    fn eval(&self, d: f32) -> f32 {
        let t = (d - NORM_TABLE_MIN) * NORM_STEPS_PER_METRE;
        if t >= 0.0 {
            let i = t as usize;
            if i + 1 < self.values.len() {
                let f = t - i as f32;
                let a = self.values[i];
                return a + (self.values[i + 1] - a) * f;
            }
        }
        1.0 / (1.0 - (-self.rate * d).exp())
    }
}

/// Natural logarithm of a positive, finite, normal `x`, to about 1e-7
/// absolute: `x = m·2^e` with `m ∈ [√½, √2)`, then
/// `ln m = 2 atanh(t)`, `t = (m−1)/(m+1)`, by its series to `t⁷`.
#[inline(always)]
pub fn fast_ln(x: f32) -> f32 {
    let bits = x.to_bits();
    // Subtracting the bits of √½ puts m in [√½, √2).
    let offset = bits.wrapping_sub(0x3f35_04f3);
    let e = (offset as i32) >> 23;
    let m = f32::from_bits(bits.wrapping_sub((e as u32) << 23));
    let t = (m - 1.0) / (m + 1.0);
    let t2 = t * t;
    let series = t * (2.0 + t2 * (2.0 / 3.0 + t2 * (2.0 / 5.0 + t2 * (2.0 / 7.0))));
    e as f32 * std::f32::consts::LN_2 + series
}

/// The per-pixel constants of one observed pixel (see [`FrameTerms`]).
#[derive(Debug, Clone, Copy, Default)]
struct PixelConsts {
    /// Observed depth; 0 marks an invalid pixel.
    y: f32,
    /// 1/σ(y).
    inv_sigma: f32,
    /// (w/T) / p_∞.
    c_tail: f32,
    /// (1−w) / (√(2π) σ p_∞).
    c_vis: f32,
    /// (1−w) λ exp(−λy + λ²σ²/2) / (2 p_∞).
    c_occ: f32,
    /// λσ/√2 (the erfc argument's offset).
    z_off: f32,
}

/// One observed frame, prepared for fast scoring: the per-pixel constants
/// of the likelihood for this frame's depths.
#[derive(Debug, Clone)]
pub struct FrameTerms {
    width: usize,
    height: usize,
    px: Vec<PixelConsts>,
    erfc: std::sync::Arc<ErfcTable>,
    norm: std::sync::Arc<NormTable>,
}

/// The two likelihood ratios of a pixel for one rendered depth:
/// `a = p_v/p_∞` and `b = p_o/p_∞`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ratios {
    /// p_v / p_∞.
    pub visible: f32,
    /// p_o / p_∞.
    pub occluded: f32,
}

impl Ratios {
    /// The log term for occlusion probability `o`.
    #[inline(always)]
    pub fn log_term(&self, o: f32) -> f32 {
        fast_ln(self.visible + (self.occluded - self.visible) * o)
    }

    /// The occlusion posterior for prior `o`.
    #[inline(always)]
    pub fn posterior(&self, o: f32) -> f32 {
        let num = self.occluded * o;
        num / (self.visible * (1.0 - o) + num)
    }
}

/// Shared, immutable lookup tables (`erfc` and the occluder normaliser for
/// one occluder rate), built once and cloned cheaply.
#[derive(Debug, Clone)]
pub struct TermTables {
    erfc: std::sync::Arc<ErfcTable>,
    norm: std::sync::Arc<NormTable>,
}

impl TermTables {
    /// Tables for `model` (the normaliser depends on its occluder rate).
    pub fn new(model: &PixelModel) -> Self {
        TermTables {
            erfc: std::sync::Arc::new(ErfcTable::new()),
            norm: std::sync::Arc::new(NormTable::new(model.occluder_rate)),
        }
    }
}

impl Default for TermTables {
    fn default() -> Self {
        TermTables::new(&PixelModel::default())
    }
}

impl FrameTerms {
    /// Prepares a `width × height` depth image (metres, row-major; 0, NaN,
    /// ∞ or beyond `model.max_depth` = no reading).
    ///
    /// # Panics
    /// If `depth.len() != width · height`.
    pub fn new(
        model: &PixelModel,
        tables: &TermTables,
        width: usize,
        height: usize,
        depth: &[f32],
    ) -> Self {
        assert_eq!(depth.len(), width * height, "depth image size");
        let l = model.occluder_rate;
        let px = depth
            .iter()
            .map(|&y| {
                let y = y as f64;
                if !model.is_valid_observation(y) {
                    return PixelConsts::default();
                }
                let s = model.sigma(y);
                let pinf = model.p_nothing(y);
                let w = model.tail_weight;
                PixelConsts {
                    y: y as f32,
                    inv_sigma: (1.0 / s) as f32,
                    c_tail: (model.tail() / pinf) as f32,
                    c_vis: ((1.0 - w) / ((2.0 * PI).sqrt() * s * pinf)) as f32,
                    c_occ: ((1.0 - w) * l * (-l * y + 0.5 * l * l * s * s).exp() / (2.0 * pinf))
                        as f32,
                    z_off: (l * s / SQRT_2) as f32,
                }
            })
            .collect();
        FrameTerms {
            width,
            height,
            px,
            erfc: tables.erfc.clone(),
            norm: tables.norm.clone(),
        }
    }

    /// Image width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Whether pixel `i` (row-major index) has a valid observation.
    #[inline(always)]
    pub fn is_valid(&self, i: usize) -> bool {
        self.px[i].y > 0.0
    }

    /// The ratios at pixel `i` for rendered depth `d`, or `None` when the
    /// pixel has no valid observation or `d` is not a finite positive depth.
    #[inline(always)]
    pub fn ratios(&self, i: usize, d: f32) -> Option<Ratios> {
        let p = &self.px[i];
        if !(p.y > 0.0 && d > 0.0 && d < f32::INFINITY) {
            return None;
        }
        let u = (d - p.y) * p.inv_sigma;
        let u2 = u * u;
        // Beyond |u| ≈ 7 the Gaussian is < 1e-11 of its peak: below f32
        // resolution next to the tail constant.
        let visible = if u2 < 50.0 {
            p.c_tail + p.c_vis * (-0.5 * u2).exp()
        } else {
            p.c_tail
        };
        let z = u * std::f32::consts::FRAC_1_SQRT_2 + p.z_off;
        let occluded = p.c_tail + p.c_occ * self.erfc.eval(-z) * self.norm.eval(d);
        Some(Ratios { visible, occluded })
    }

    /// The log term at pixel `i` for rendered depth `d` and occlusion
    /// probability `o` (0 where the pixel does not take part).
    #[inline(always)]
    pub fn log_term(&self, i: usize, d: f32, o: f32) -> f32 {
        match self.ratios(i, d) {
            Some(r) => r.log_term(o),
            None => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_densities_are_normalised_over_y() {
        // ∫ p_v dy over [0, 6] ≈ 1 (the Gaussian lies well inside), and
        // p_o integrates to ≈ 1 when d is well inside too.
        let m = PixelModel::default();
        let d = 1.5;
        let n = 600_000;
        let h = 6.0 / n as f64;
        let (mut iv, mut io) = (0.0, 0.0);
        for k in 0..n {
            let y = (k as f64 + 0.5) * h;
            iv += m.p_visible(y, d) * h;
            io += m.p_occluded(y, d) * h;
        }
        assert!((iv - 1.0).abs() < 1e-3, "{iv}");
        assert!((io - 1.0).abs() < 1e-2, "{io}");
    }

    #[test]
    fn exact_formula_is_stable_far_from_the_surface() {
        let m = PixelModel::default();
        for &(y, d) in &[
            (0.5, 5.9),
            (5.9, 0.5),
            (1.0, 1.0),
            (3.0, 0.01),
            (0.01, 20.0),
        ] {
            for &o in &[0.0, 0.1, 1.0] {
                let t = m.log_term(y, d, o);
                assert!(t.is_finite(), "y={y} d={d} o={o}: {t}");
                let post = m.occlusion_posterior(y, d, o);
                assert!((0.0..=1.0).contains(&post), "{post}");
            }
        }
        // Observed well in front of the render: occlusion explains it better.
        assert!(m.p_occluded(1.0, 1.5) > 10.0 * m.p_visible(1.0, 1.5));
        // Observed at the render: visibility explains it better.
        assert!(m.p_visible(1.5, 1.5) > 10.0 * m.p_occluded(1.5, 1.5));
        assert_eq!(m.log_term(0.0, 1.0, 0.1), 0.0);
        assert_eq!(m.log_term(1.0, f64::INFINITY, 0.1), 0.0);
    }

    #[test]
    fn fast_terms_match_the_exact_formula() {
        let m = PixelModel::default();
        let tables = TermTables::default();
        let ys: Vec<f32> = (1..=300).map(|i| i as f32 * 0.02).collect();
        let frame = FrameTerms::new(&m, &tables, ys.len(), 1, &ys);
        let mut worst: f64 = 0.0;
        for (i, &y) in ys.iter().enumerate() {
            let y64 = y as f64;
            let s = m.sigma(y64);
            let mut ds: Vec<f64> = (-80..=80).map(|k| y64 + k as f64 * 0.1 * s).collect();
            ds.extend((1..=80).map(|k| k as f64 * 0.1));
            for d in ds {
                if d <= 0.05 {
                    continue;
                }
                for &o in &[0.0f64, 0.1, 0.25, 0.7, 1.0] {
                    let exact = m.log_term(y64, d, o);
                    let fast = frame.log_term(i, d as f32, o as f32) as f64;
                    worst = worst.max((exact - fast).abs());
                }
                let r = frame.ratios(i, d as f32).unwrap();
                let post = r.posterior(0.3) as f64;
                assert!((post - m.occlusion_posterior(y64, d, 0.3)).abs() < 1e-3);
            }
        }
        // f32 arithmetic plus the erfc table (step 1/256): well below the
        // scale of any decision (a term differs by ~1 between a good and a
        // bad pixel).
        assert!(worst < 2e-3, "worst |fast − exact| = {worst}");
    }

    #[test]
    fn fast_ln_matches_ln() {
        let mut worst: f64 = 0.0;
        let mut x = 1e-30f32;
        while x < 1e30 {
            worst = worst.max((fast_ln(x) as f64 - (x as f64).ln()).abs());
            x *= 1.000_37;
        }
        assert!(worst < 1e-5, "{worst}");
        assert_eq!(fast_ln(1.0), 0.0);
    }

    #[test]
    fn norm_table_matches_the_formula() {
        let t = NormTable::new(LN_2);
        let mut d = 0.01f32;
        while d < 20.0 {
            let exact = 1.0 / -(-(LN_2) * d as f64).exp_m1();
            // Linear interpolation error h²/8·g'' is largest at the table's
            // start (0.25 m: ≈ 6e-5 relative); a relative error ε in p_o
            // moves a log term by at most ε.
            assert!((t.eval(d) as f64 / exact - 1.0).abs() < 1e-4, "{d}");
            d += 0.0007;
        }
    }

    #[test]
    fn invalid_pixels_and_empty_renders_do_not_count() {
        let m = PixelModel::default();
        let tables = TermTables::default();
        let frame = FrameTerms::new(&m, &tables, 4, 1, &[0.0, f32::NAN, 7.0, 1.0]);
        for i in 0..3 {
            assert!(!frame.is_valid(i));
            assert_eq!(frame.log_term(i, 1.0, 0.1), 0.0);
        }
        assert!(frame.is_valid(3));
        assert_eq!(frame.log_term(3, f32::INFINITY, 0.1), 0.0);
        assert!(frame.log_term(3, 1.0, 0.1) > 0.0);
    }
}
