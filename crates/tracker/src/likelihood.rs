//! The robust per-pixel depth likelihood with Rao-Blackwellised occlusion.
//!
//! Published defaults (the authors' public C++ tracker), for observed depth `y` and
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
//! every pixel's `y`-dependent constants, so that one term costs one inlined
//! polynomial `exp` for the Gaussian, one for the occluder normaliser, one
//! fast `ln` and a lookup in a fine `erfc` table, in f32; over a row span
//! ([`FrameTerms::log_terms_row`]) everything but the table reads is
//! vectorised. A unit test bounds its difference from the exact formula.

use std::f64::consts::{LN_2, PI, SQRT_2};

use crate::process::ParamError;
use crate::team::Team;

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
            flag: None,
            reason: format!("must be {what}, got {v}"),
        };
        if !(self.sigma_const.is_finite() && self.sigma_const > 0.0) {
            return Err(
                bad("likelihood.sigma_const", self.sigma_const, "> 0").with_flag("pixel-sigma")
            );
        }
        if !(self.sigma_quad.is_finite() && self.sigma_quad >= 0.0) {
            return Err(
                bad("likelihood.sigma_quad", self.sigma_quad, "≥ 0").with_flag("pixel-sigma-quad")
            );
        }
        if !(self.tail_weight > 0.0 && self.tail_weight < 1.0) {
            return Err(bad("likelihood.tail_weight", self.tail_weight, "in (0, 1)")
                .with_flag("tail-weight"));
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
/// Stored as the pairs bracketing each cell, `[erfc(x_i), erfc(x_{i+1})]`,
/// so that a lookup is one 8-byte load (the AVX2 kernels load 8 lanes'
/// pairs and deinterleave them).
#[derive(Debug, Clone)]
struct ErfcTable {
    pairs: Vec<[f32; 2]>,
}

const ERFC_RANGE: f32 = 6.0;
const ERFC_STEPS_PER_UNIT: f32 = 256.0;

impl ErfcTable {
    fn new() -> Self {
        let n = (2.0 * ERFC_RANGE * ERFC_STEPS_PER_UNIT) as usize + 2;
        let values = (0..n)
            .map(|i| libm::erfc(i as f64 / ERFC_STEPS_PER_UNIT as f64 - ERFC_RANGE as f64) as f32)
            .collect::<Vec<f32>>();
        let pairs = values.windows(2).map(|w| [w[0], w[1]]).collect();
        ErfcTable { pairs }
    }

    /// The table coordinate of `x`, clamped so that the table ends (which
    /// hold erfc(∓6): 2 and 2·10⁻¹⁷, the limits to f32 resolution next to
    /// the tail constant they are added to) stand for everything beyond.
    #[inline(always)]
    fn coord(&self, x: f32) -> f32 {
        let last = self.last_cell() as f32;
        ((x + ERFC_RANGE) * ERFC_STEPS_PER_UNIT).clamp(0.0, last)
    }

    /// The two table values bracketing coordinate `t` (from [`Self::coord`]).
    #[inline(always)]
    fn pair(&self, t: f32) -> (f32, f32) {
        self.pair_at(table_index(t))
    }

    /// The table values at `i` and `i + 1` (`i = table_index(t)`; a separate step
    /// so that the conversion vectorises over a chunk; the `min` lets the
    /// compiler drop the bounds checks).
    #[inline(always)]
    fn pair_at(&self, i: i32) -> (f32, f32) {
        let [a, b] = self.pairs[(i as usize).min(self.last_cell())];
        (a, b)
    }

    /// The last cell's index.
    #[inline(always)]
    fn last_cell(&self) -> usize {
        self.pairs.len() - 1
    }

    /// [`Self::pair_at`] of every lane.
    #[inline(always)]
    fn pairs_of(&self, ti: &[i32; CHUNK]) -> ([f32; CHUNK], [f32; CHUNK]) {
        let mut a = [0.0f32; CHUNK];
        let mut b = [0.0f32; CHUNK];
        for j in 0..CHUNK {
            (a[j], b[j]) = self.pair_at(ti[j]);
        }
        (a, b)
    }

    /// [`Self::pairs_of`] with AVX2: each lane's pair is one 8-byte load,
    /// and 8 lanes' pairs are deinterleaved in registers (lane arrays
    /// assembled from scalar stores stall the vector loads that read them).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    fn pairs_avx2(&self, ti: &[i32; CHUNK]) -> ([f32; CHUNK], [f32; CHUNK]) {
        use std::arch::x86_64::*;
        let last = self.last_cell();
        let mut a = [0.0f32; CHUNK];
        let mut b = [0.0f32; CHUNK];
        for h in 0..CHUNK / 8 {
            let p = |j: usize| -> *const f64 {
                let pair: &[f32; 2] = &self.pairs[(ti[8 * h + j] as usize).min(last)];
                pair.as_ptr().cast()
            };
            // SAFETY: each pointer addresses 8 readable bytes (one pair);
            // these loads have no alignment requirement.
            let (v0, v1, v2, v3) = unsafe {
                (
                    _mm_loadh_pd(_mm_load_sd(p(0)), p(1)),
                    _mm_loadh_pd(_mm_load_sd(p(2)), p(3)),
                    _mm_loadh_pd(_mm_load_sd(p(4)), p(5)),
                    _mm_loadh_pd(_mm_load_sd(p(6)), p(7)),
                )
            };
            // [a0 b0 a1 b1 | a4 b4 a5 b5] and [a2 b2 a3 b3 | a6 b6 a7 b7].
            let lo = _mm256_castpd_ps(_mm256_set_m128d(v2, v0));
            let hi = _mm256_castpd_ps(_mm256_set_m128d(v3, v1));
            let va = _mm256_shuffle_ps::<0x88>(lo, hi);
            let vb = _mm256_shuffle_ps::<0xDD>(lo, hi);
            let (da, db): (&mut [f32; 8], &mut [f32; 8]) = (
                (&mut a[8 * h..8 * h + 8]).try_into().expect("8 lanes"),
                (&mut b[8 * h..8 * h + 8]).try_into().expect("8 lanes"),
            );
            // SAFETY: `da`, `db` are 8 writable f32 each.
            unsafe {
                _mm256_storeu_ps(da.as_mut_ptr(), va);
                _mm256_storeu_ps(db.as_mut_ptr(), vb);
            }
        }
        (a, b)
    }
}

/// The table cell of coordinate `t ∈ [0, 2²²)`: `⌊t⌋`, except that an
/// integer `t` may give `t − 1` (the interpolation weight is then 1, the
/// same value). Computed with float bits (`t − ½` rounded by adding 2²³)
/// instead of `as i32`, whose saturating conversion does not vectorise.
/// The shift is 1.5·2²³ so that every sum, `t − ½ ≥ −½` included, lies in
/// `[2²³, 2²⁴)`, where the f32 ulp is exactly 1.
#[inline(always)]
fn table_index(t: f32) -> i32 {
    const SHIFT: f32 = 12_582_912.0; // 1.5·2²³
    ((t - 0.5) + SHIFT).to_bits() as i32 - SHIFT.to_bits() as i32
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

/// `e^x` for `x ≤ 0` (clamped below at −87, where `e^x` is still a normal
/// f32), to about 2·10⁻⁷ relative, branch-free and inlined:
/// `x = n·ln 2 + r` with `n` rounded to nearest (the 1.5·2²³ trick, no
/// `round` call) and `|r| ≤ ½ ln 2`, `e^r` by its Taylor series to `r⁶`,
/// `2ⁿ` written into the exponent bits.
#[inline(always)]
pub fn fast_exp_neg(x: f32) -> f32 {
    const SHIFTER: f32 = 12_582_912.0;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    let x = x.clamp(-87.0, 0.0);
    // `x·log2 e` rounded to an integer, both as a float and (from the bits
    // of the shifted sum, whose ulp is 1) as an integer: no saturating
    // float-to-int conversion, which does not vectorise well.
    let shifted = x * std::f32::consts::LOG2_E + SHIFTER;
    let n = shifted - SHIFTER;
    let k = shifted.to_bits() as i32 - SHIFTER.to_bits() as i32;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let scale = f32::from_bits(((k + 127) as u32) << 23);
    p * scale
}

/// The per-pixel constants of one observed frame, one array per quantity
/// (so that a row span of each is contiguous and loads as SIMD vectors).
#[derive(Debug, Clone, Default, PartialEq)]
struct PixelConsts {
    /// Observed depth; 0 marks an invalid pixel.
    y: Vec<f32>,
    /// 1/σ(y) (0 at invalid pixels).
    inv_sigma: Vec<f32>,
    /// (w/T) / p_∞.
    c_tail: Vec<f32>,
    /// (1−w) / (√(2π) σ p_∞).
    c_vis: Vec<f32>,
    /// (1−w) λ exp(−λy + λ²σ²/2) / (2 p_∞).
    c_occ: Vec<f32>,
    /// λσ/√2 (the erfc argument's offset).
    z_off: Vec<f32>,
    /// The same six per pixel, `[y, 1/σ, z_off, c_tail, c_vis, c_occ, 0,
    /// 0]`: one 32-byte load per pixel for the gathered kernel, which
    /// transposes 8 of them into the six lane vectors.
    packed: Vec<[f32; 8]>,
}

/// One observed frame, prepared for fast scoring: the per-pixel constants
/// of the likelihood for this frame's depths.
#[derive(Debug, Clone)]
pub struct FrameTerms {
    width: usize,
    height: usize,
    px: PixelConsts,
    erfc: std::sync::Arc<ErfcTable>,
    /// The occluder rate λ (f32), for the normaliser `1/(1 − e^{−λd})`.
    rate: f32,
}

/// The two likelihood ratios of a pixel for one rendered depth:
/// `a = p_v/p_∞` and `b = p_o/p_∞`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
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

/// Shared, immutable lookup tables (`erfc`) and the occluder rate, built
/// once and cloned cheaply.
#[derive(Debug, Clone)]
pub struct TermTables {
    erfc: std::sync::Arc<ErfcTable>,
    rate: f32,
}

impl TermTables {
    /// Tables for `model` (the occluder normaliser uses its rate).
    pub fn new(model: &PixelModel) -> Self {
        TermTables {
            erfc: std::sync::Arc::new(ErfcTable::new()),
            rate: model.occluder_rate as f32,
        }
    }
}

impl Default for TermTables {
    fn default() -> Self {
        TermTables::new(&PixelModel::default())
    }
}

/// The per-pixel constants of an observed depth `y` (metres), in the order
/// of [`PixelConsts::packed`], or `None` for an invalid observation.
fn pixel_consts(model: &PixelModel, y: f64) -> Option<[f32; 6]> {
    if !model.is_valid_observation(y) {
        return None;
    }
    let l = model.occluder_rate;
    let s = model.sigma(y);
    let pinf = model.p_nothing(y);
    let w = model.tail_weight;
    Some([
        y as f32,
        (1.0 / s) as f32,
        (l * s / SQRT_2) as f32,
        (model.tail() / pinf) as f32,
        ((1.0 - w) / ((2.0 * PI).sqrt() * s * pinf)) as f32,
        ((1.0 - w) * l * (-l * y + 0.5 * l * l * s * s).exp() / (2.0 * pinf)) as f32,
    ])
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
        Self::build(model, tables, width, height, depth, None)
    }

    /// [`FrameTerms::new`] with the per-pixel constants computed in bands of
    /// rows on `team`'s threads (the same values: each pixel's are computed
    /// alone).
    ///
    /// # Panics
    /// If `depth.len() != width · height`.
    pub fn new_on(
        model: &PixelModel,
        tables: &TermTables,
        width: usize,
        height: usize,
        depth: &[f32],
        team: &Team,
    ) -> Self {
        Self::build(model, tables, width, height, depth, Some(team))
    }

    fn build(
        model: &PixelModel,
        tables: &TermTables,
        width: usize,
        height: usize,
        depth: &[f32],
        team: Option<&Team>,
    ) -> Self {
        assert_eq!(depth.len(), width * height, "depth image size");
        let n = depth.len();
        let mut px = PixelConsts {
            y: vec![0.0; n],
            inv_sigma: vec![0.0; n],
            c_tail: vec![0.0; n],
            c_vis: vec![0.0; n],
            c_occ: vec![0.0; n],
            z_off: vec![0.0; n],
            packed: vec![[0.0; 8]; n],
        };
        // Bands of whole rows, 8 rows or more each.
        let band = (8 * width).max(1);
        let mut bands: Vec<_> = depth
            .chunks(band)
            .zip(px.y.chunks_mut(band))
            .zip(px.inv_sigma.chunks_mut(band))
            .zip(px.z_off.chunks_mut(band))
            .zip(px.c_tail.chunks_mut(band))
            .zip(px.c_vis.chunks_mut(band))
            .zip(px.c_occ.chunks_mut(band))
            .zip(px.packed.chunks_mut(band))
            .map(|(((((((d, y), is), zo), ct), cv), co), pk)| (d, [y, is, zo, ct, cv, co], pk))
            .collect();
        let fill = |_: usize, (d, out, pk): &mut (&[f32], [&mut [f32]; 6], &mut [[f32; 8]])| {
            for (i, &y) in d.iter().enumerate() {
                if let Some(c) = pixel_consts(model, y as f64) {
                    for (o, v) in out.iter_mut().zip(c) {
                        o[i] = v;
                    }
                    pk[i][..6].copy_from_slice(&c);
                }
            }
        };
        match team {
            Some(t) => t.for_each_mut(&mut bands, fill),
            None => bands.iter_mut().enumerate().for_each(|(i, b)| fill(i, b)),
        }
        FrameTerms {
            width,
            height,
            px,
            erfc: tables.erfc.clone(),
            rate: tables.rate,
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
        self.px.y[i] > 0.0
    }

    /// Stage 1 of a term (branch-free, vectorisable): whether the pixel
    /// takes part, the standardised residual `u = (d − y)/σ` and the erfc
    /// table coordinate of `−(u/√2 + λσ/√2)`, clamped to the table. A depth
    /// that does not take part is replaced by 1 m so everything stays finite.
    #[inline(always)]
    fn stage1(&self, y: f32, inv_sigma: f32, z_off: f32, d: f32) -> (bool, f32, f32, f32) {
        // `&`, not `&&`: no branch, so that chunks vectorise.
        let keep = (y > 0.0) & (d > 0.0) & (d < f32::INFINITY);
        let d = if keep { d } else { 1.0 };
        let u = (d - y) * inv_sigma;
        let z = u * std::f32::consts::FRAC_1_SQRT_2 + z_off;
        (keep, d, u, self.erfc.coord(-z))
    }

    /// Stage 3 of a term (branch-free, vectorisable): the two ratios from
    /// the residual, the erfc table values `a`, `b` bracketing coordinate
    /// `t`, and the normaliser computed with [`fast_exp_neg`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn stage3(
        &self,
        c_tail: f32,
        c_vis: f32,
        c_occ: f32,
        d: f32,
        u: f32,
        t: f32,
        a: f32,
        b: f32,
    ) -> Ratios {
        let f = t - table_index(t) as f32;
        let erfc = a + (b - a) * f;
        let norm = self.normaliser(d);
        Ratios {
            visible: c_tail + c_vis * fast_exp_neg(-0.5 * u * u),
            occluded: c_tail + c_occ * erfc * norm,
        }
    }

    /// The occluder normaliser `1/(1 − e^{−λd})` for a rendered depth `d`
    /// (computed, not tabulated: about 2·10⁻⁷/(λd) relative error, 3·10⁻⁵ at
    /// 1 cm).
    #[inline(always)]
    fn normaliser(&self, d: f32) -> f32 {
        1.0 / (1.0 - fast_exp_neg(-self.rate * d))
    }

    /// The ratios at pixel `i` for rendered depth `d`, or `None` when the
    /// pixel has no valid observation or `d` is not a finite positive depth.
    #[inline(always)]
    pub fn ratios(&self, i: usize, d: f32) -> Option<Ratios> {
        let p = &self.px;
        let (keep, d, u, t) = self.stage1(p.y[i], p.inv_sigma[i], p.z_off[i], d);
        if !keep {
            return None;
        }
        let (a, b) = self.erfc.pair(t);
        Some(self.stage3(p.c_tail[i], p.c_vis[i], p.c_occ[i], d, u, t, a, b))
    }

    /// The log term at pixel `i` for rendered depth `d` and occlusion
    /// probability `o` (0 where the pixel does not take part).
    ///
    /// Bit-identical to what [`FrameTerms::log_terms_row`] gives for the
    /// same pixel (the same f32 operations in the same order).
    #[inline(always)]
    pub fn log_term(&self, i: usize, d: f32, o: f32) -> f32 {
        match self.ratios(i, d) {
            Some(r) => r.log_term(o),
            None => 0.0,
        }
    }

    /// The log terms of the contiguous pixels `start..start + d.len()` for
    /// rendered depths `d` and occlusion probabilities `o`, written to
    /// `out`; returns their f64 sum (see [`lane_sum`] for its order). Only
    /// the erfc table reads run per pixel; the rest runs over 16-pixel
    /// chunks that the compiler vectorises: with AVX2 when the CPU has it
    /// (checked once at run time), SSE2 otherwise. Both give the same bits
    /// (no fused multiply-add is used).
    ///
    /// # Panics
    /// If the slices' lengths differ or the span leaves the image.
    pub fn log_terms_row(&self, start: usize, d: &[f32], o: &[f32], out: &mut [f32]) -> f64 {
        let n = d.len();
        assert!(o.len() == n && out.len() == n, "row slice lengths");
        assert!(start + n <= self.px.y.len(), "row span leaves the image");
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            // SAFETY: the CPU supports AVX2 (checked above).
            return unsafe { self.log_terms_row_avx2(start, d, o, out) };
        }
        self.log_terms_row_impl::<false>(start, d, o, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn log_terms_row_avx2(&self, start: usize, d: &[f32], o: &[f32], out: &mut [f32]) -> f64 {
        self.log_terms_row_impl::<true>(start, d, o, out)
    }

    #[inline(always)]
    fn log_terms_row_impl<const AVX2: bool>(
        &self,
        start: usize,
        d: &[f32],
        o: &[f32],
        out: &mut [f32],
    ) -> f64 {
        let n = d.len();
        let mut lanes = [0.0f64; SUM_LANES];
        let mut c0 = 0;
        while c0 < n {
            let m = CHUNK.min(n - c0);
            let r = c0..c0 + m;
            let ch = self.chunk_row(start + c0, &d[r.clone()], &o[r.clone()]);
            let outc = &mut out[r];
            match self.chunk_terms::<AVX2>(&ch) {
                Some(t) => {
                    outc.copy_from_slice(&t[..m]);
                    for (j, &v) in t.iter().enumerate() {
                        lanes[j % SUM_LANES] += v as f64;
                    }
                }
                // Nothing rendered or nothing observed here (common: the
                // background of a footprint rectangle).
                None => outc.fill(0.0),
            }
            c0 += m;
        }
        lanes.iter().sum()
    }

    /// The inputs of pixels `start..start + d.len()` (at most [`CHUNK`]) as
    /// one padded chunk.
    #[inline(always)]
    fn chunk_row(&self, start: usize, d: &[f32], o: &[f32]) -> Chunk {
        let p = &self.px;
        let m = d.len();
        let r = start..start + m;
        let mut ch = Chunk::default();
        for (dst, src) in ch.consts.iter_mut().zip([
            &p.y[r.clone()],
            &p.inv_sigma[r.clone()],
            &p.z_off[r.clone()],
            &p.c_tail[r.clone()],
            &p.c_vis[r.clone()],
            &p.c_occ[r],
        ]) {
            dst[..m].copy_from_slice(src);
        }
        ch.d[..m].copy_from_slice(d);
        ch.o[..m].copy_from_slice(o);
        ch
    }

    /// The inputs of pixels `idx` (at most [`CHUNK`]) as one padded chunk.
    #[inline(always)]
    fn chunk_at(&self, idx: &[u32], d: &[f32], o: &[f32]) -> Chunk {
        let p = &self.px;
        let m = idx.len();
        // Every array sliced to one length, so one bounds check per pixel
        // serves all six loads.
        let len = p.y.len();
        let (y, is, zo) = (&p.y[..len], &p.inv_sigma[..len], &p.z_off[..len]);
        let (ct, cv, co) = (&p.c_tail[..len], &p.c_vis[..len], &p.c_occ[..len]);
        let mut ch = Chunk::default();
        for (j, &i) in idx.iter().enumerate() {
            let i = i as usize;
            ch.consts[0][j] = y[i];
            ch.consts[1][j] = is[i];
            ch.consts[2][j] = zo[i];
            ch.consts[3][j] = ct[i];
            ch.consts[4][j] = cv[i];
            ch.consts[5][j] = co[i];
        }
        ch.d[..m].copy_from_slice(d);
        ch.o[..m].copy_from_slice(o);
        ch
    }

    /// The two ratios of every lane of `ch` and whether it takes part, or
    /// `None` if no lane does. Fixed-length loops, so that they vectorise.
    /// `AVX2`: called from a function compiled for AVX2 (table reads use
    /// [`ErfcTable::pairs_avx2`]).
    #[inline(always)]
    fn chunk_ratios<const AVX2: bool>(&self, ch: &Chunk) -> Option<ChunkRatios> {
        let [yc, ic, zc, tc, vc, oc] = &ch.consts;
        let mut keep = [false; CHUNK];
        let mut ds = [0.0f32; CHUNK];
        let mut u = [0.0f32; CHUNK];
        let mut t = [0.0f32; CHUNK];
        for j in 0..CHUNK {
            (keep[j], ds[j], u[j], t[j]) = self.stage1(yc[j], ic[j], zc[j], ch.d[j]);
        }
        if !keep.iter().fold(false, |acc, &k| acc | k) {
            return None;
        }
        let mut ti = [0i32; CHUNK];
        for j in 0..CHUNK {
            ti[j] = table_index(t[j]);
        }
        let (a, b) = self.erfc_pairs::<AVX2>(&ti);
        let mut r = ChunkRatios {
            keep,
            visible: [0.0; CHUNK],
            occluded: [0.0; CHUNK],
        };
        for j in 0..CHUNK {
            let x = self.stage3(tc[j], vc[j], oc[j], ds[j], u[j], t[j], a[j], b[j]);
            r.visible[j] = x.visible;
            r.occluded[j] = x.occluded;
        }
        Some(r)
    }

    /// The erfc table pairs of every lane.
    #[inline(always)]
    fn erfc_pairs<const AVX2: bool>(&self, ti: &[i32; CHUNK]) -> ([f32; CHUNK], [f32; CHUNK]) {
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: `AVX2` is set only by callers compiled for AVX2,
            // which run only where the CPU has it.
            return unsafe { self.erfc.pairs_avx2(ti) };
        }
        self.erfc.pairs_of(ti)
    }

    /// The log terms of the lanes of `ch` (0 where a lane does not take
    /// part), or `None` if none does.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // lane-indexed loops vectorise
    fn chunk_terms<const AVX2: bool>(&self, ch: &Chunk) -> Option<[f32; CHUNK]> {
        let r = self.chunk_ratios::<AVX2>(ch)?;
        let mut out = [0.0f32; CHUNK];
        for j in 0..CHUNK {
            let x = Ratios {
                visible: r.visible[j],
                occluded: r.occluded[j],
            };
            let v = x.log_term(ch.o[j]);
            out[j] = if r.keep[j] { v } else { 0.0 };
        }
        Some(out)
    }

    /// The log terms of the pixels `idx` (row-major indices, any order) for
    /// rendered depths `d` and occlusion probabilities `o`, written to
    /// `out`: the scattered form of [`FrameTerms::log_terms_row`], for
    /// callers that collected the few changed pixels of many short spans
    /// (the per-pixel constants are gathered, the arithmetic then runs over
    /// full 16-pixel chunks). Bit-identical to [`FrameTerms::log_term`].
    ///
    /// # Panics
    /// If the slices' lengths differ or an index is outside the image.
    pub fn log_terms_at(&self, idx: &[u32], d: &[f32], o: &[f32], out: &mut [f32]) {
        let n = idx.len();
        assert!(
            d.len() == n && o.len() == n && out.len() == n,
            "slice lengths"
        );
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            // SAFETY: the CPU supports AVX2 (checked above).
            return unsafe { self.log_terms_at_avx2(idx, d, o, out) };
        }
        self.log_terms_at_impl::<false>(idx, d, o, out, Self::chunk_at)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn log_terms_at_avx2(&self, idx: &[u32], d: &[f32], o: &[f32], out: &mut [f32]) {
        self.log_terms_at_impl::<true>(idx, d, o, out, |f, i, d, o| f.chunk_at_avx2(i, d, o))
    }

    #[inline(always)]
    fn log_terms_at_impl<const AVX2: bool>(
        &self,
        idx: &[u32],
        d: &[f32],
        o: &[f32],
        out: &mut [f32],
        gather: impl Fn(&Self, &[u32], &[f32], &[f32]) -> Chunk,
    ) {
        let mut c0 = 0;
        while c0 < idx.len() {
            let m = CHUNK.min(idx.len() - c0);
            let r = c0..c0 + m;
            let ch = gather(self, &idx[r.clone()], &d[r.clone()], &o[r.clone()]);
            match self.chunk_terms::<AVX2>(&ch) {
                Some(t) => out[r].copy_from_slice(&t[..m]),
                None => out[r].fill(0.0),
            }
            c0 += m;
        }
    }

    /// [`FrameTerms::chunk_at`] with AVX2: each pixel's six constants are
    /// one 32-byte load from `packed`, and 8 such rows are transposed in
    /// registers into the lane vectors (assembling them from scalar
    /// stores instead stalls every vector load that reads them back).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    fn chunk_at_avx2(&self, idx: &[u32], d: &[f32], o: &[f32]) -> Chunk {
        use std::arch::x86_64::*;
        let packed = &self.px.packed;
        let m = idx.len();
        let mut ch = Chunk::default();
        let mut base = 0;
        while base < m {
            let mut r = [_mm256_setzero_ps(); 8];
            for (j, row) in r.iter_mut().enumerate().take(m - base) {
                let p: &[f32; 8] = &packed[idx[base + j] as usize];
                // SAFETY: `p` points at 8 readable f32.
                *row = unsafe { _mm256_loadu_ps(p.as_ptr()) };
            }
            let t0 = _mm256_unpacklo_ps(r[0], r[1]);
            let t1 = _mm256_unpackhi_ps(r[0], r[1]);
            let t2 = _mm256_unpacklo_ps(r[2], r[3]);
            let t3 = _mm256_unpackhi_ps(r[2], r[3]);
            let t4 = _mm256_unpacklo_ps(r[4], r[5]);
            let t5 = _mm256_unpackhi_ps(r[4], r[5]);
            let t6 = _mm256_unpacklo_ps(r[6], r[7]);
            let t7 = _mm256_unpackhi_ps(r[6], r[7]);
            let s0 = _mm256_shuffle_ps::<0x44>(t0, t2);
            let s1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let s2 = _mm256_shuffle_ps::<0x44>(t1, t3);
            let s3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
            let s4 = _mm256_shuffle_ps::<0x44>(t4, t6);
            let s5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
            let s6 = _mm256_shuffle_ps::<0x44>(t5, t7);
            let s7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
            // Column c of the 8 rows: constant c of the 8 pixels.
            let cols = [
                _mm256_permute2f128_ps::<0x20>(s0, s4),
                _mm256_permute2f128_ps::<0x20>(s1, s5),
                _mm256_permute2f128_ps::<0x20>(s2, s6),
                _mm256_permute2f128_ps::<0x20>(s3, s7),
                _mm256_permute2f128_ps::<0x31>(s0, s4),
                _mm256_permute2f128_ps::<0x31>(s1, s5),
            ];
            for (dst, v) in ch.consts.iter_mut().zip(cols) {
                let lanes: &mut [f32; 8] = (&mut dst[base..base + 8]).try_into().expect("8 lanes");
                // SAFETY: `lanes` is 8 writable f32.
                unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), v) };
            }
            base += 8;
        }
        ch.d[..m].copy_from_slice(d);
        ch.o[..m].copy_from_slice(o);
        ch
    }

    /// Replaces the occlusion probabilities `o` of pixels
    /// `start..start + d.len()` by their posterior for rendered depths `d`
    /// (pixels that do not take part keep theirs): the row form of
    /// [`Ratios::posterior`], vectorised like [`FrameTerms::log_terms_row`]
    /// and bit-identical to it pixel by pixel.
    ///
    /// # Panics
    /// If the slices' lengths differ or the span leaves the image.
    pub fn posterior_row(&self, start: usize, d: &[f32], o: &mut [f32]) {
        assert!(o.len() == d.len(), "row slice lengths");
        assert!(
            start + d.len() <= self.px.y.len(),
            "row span leaves the image"
        );
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            // SAFETY: the CPU supports AVX2 (checked above).
            return unsafe { self.posterior_row_avx2(start, d, o) };
        }
        self.posterior_row_impl::<false>(start, d, o)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn posterior_row_avx2(&self, start: usize, d: &[f32], o: &mut [f32]) {
        self.posterior_row_impl::<true>(start, d, o)
    }

    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // lane-indexed loops vectorise
    fn posterior_row_impl<const AVX2: bool>(&self, start: usize, d: &[f32], o: &mut [f32]) {
        let n = d.len();
        let mut c0 = 0;
        while c0 < n {
            let m = CHUNK.min(n - c0);
            let r = c0..c0 + m;
            let ch = self.chunk_row(start + c0, &d[r.clone()], &o[r.clone()]);
            if let Some(x) = self.chunk_ratios::<AVX2>(&ch) {
                let mut post = [0.0f32; CHUNK];
                for j in 0..CHUNK {
                    let v = Ratios {
                        visible: x.visible[j],
                        occluded: x.occluded[j],
                    }
                    .posterior(ch.o[j]);
                    post[j] = if x.keep[j] { v } else { ch.o[j] };
                }
                o[r].copy_from_slice(&post[..m]);
            }
            c0 += m;
        }
    }
}

/// The inputs of one chunk of pixels, padded to [`CHUNK`] lanes (padding
/// lanes have `y = 0`: they do not take part): the per-pixel constants
/// `[y, 1/σ, z_off, c_tail, c_vis, c_occ]`, rendered depths and occlusion
/// probabilities.
#[derive(Debug, Clone, Copy, Default)]
struct Chunk {
    consts: [[f32; CHUNK]; 6],
    d: [f32; CHUNK],
    o: [f32; CHUNK],
}

/// The ratios of one chunk, structure of arrays.
#[derive(Debug, Clone, Copy)]
struct ChunkRatios {
    keep: [bool; CHUNK],
    visible: [f32; CHUNK],
    occluded: [f32; CHUNK],
}

/// Pixels per vectorised chunk of the row kernels.
const CHUNK: usize = 16;

/// Independent f64 accumulators of a row sum.
pub const SUM_LANES: usize = 8;

/// The f64 sum of `terms` in the order [`FrameTerms::log_terms_row`] uses:
/// term `j` of each 16-pixel chunk is added to accumulator `j mod 8` (so the
/// additions run in parallel instead of as one dependent chain), and the
/// accumulators are added in order at the end.
pub fn lane_sum(terms: &[f32]) -> f64 {
    let mut lanes = [0.0f64; SUM_LANES];
    for c in terms.chunks(CHUNK) {
        for (j, &v) in c.iter().enumerate() {
            lanes[j % SUM_LANES] += v as f64;
        }
    }
    lanes.iter().sum()
}

/// Whether this CPU has AVX2 (detected once).
#[cfg(target_arch = "x86_64")]
fn has_avx2() -> bool {
    use std::sync::OnceLock;
    static AVX2: OnceLock<bool> = OnceLock::new();
    *AVX2.get_or_init(|| std::arch::is_x86_feature_detected!("avx2"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_index_is_the_floor_or_one_below_at_integers() {
        let table = ErfcTable::new();
        let last = table.last_cell() as f32;
        let mut t = 0.0f32;
        while t <= last {
            for probe in [t, t + 0.001, t + 0.25, t + 0.5, t + 0.75, t + 0.999] {
                let probe = probe.min(last);
                let i = table_index(probe);
                let floor = probe.floor() as i32;
                let ok = i == floor || (probe == probe.floor() && i == floor - 1 && i >= 0);
                assert!(ok, "t = {probe}: index {i}, floor {floor}");
                let f = probe - i as f32;
                assert!((0.0..=1.0).contains(&f), "t = {probe}: weight {f}");
            }
            t += 1.0;
        }
    }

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
    fn row_terms_equal_pixel_terms_bit_for_bit() {
        let m = PixelModel::default();
        let tables = TermTables::default();
        let n = 203;
        let ys: Vec<f32> = (0..n)
            .map(|i| match i % 17 {
                3 => 0.0,
                5 => f32::NAN,
                _ => 0.5 + 0.013 * i as f32,
            })
            .collect();
        let ds: Vec<f32> = (0..n)
            .map(|i| match i % 13 {
                2 => f32::INFINITY,
                7 => 0.3 + 0.021 * i as f32,
                _ => ys[i] + 0.004 * ((i % 9) as f32 - 4.0),
            })
            .collect();
        let os: Vec<f32> = (0..n).map(|i| (i % 11) as f32 / 10.0).collect();
        let frame = FrameTerms::new(&m, &tables, n, 1, &ys);
        // Lengths 200, 199, 188 and 160: last chunks of 8, 7, 12 and 16 pixels.
        for start in [0usize, 1, 12, 40] {
            let len = n - start - 3;
            let mut out = vec![f32::NAN; len];
            let span = start..start + len;
            let total = frame.log_terms_row(start, &ds[span.clone()], &os[span.clone()], &mut out);
            for (j, &t) in out.iter().enumerate() {
                let i = start + j;
                assert_eq!(
                    t.to_bits(),
                    frame.log_term(i, ds[i], os[i]).to_bits(),
                    "{i}"
                );
            }
            assert_eq!(total, lane_sum(&out));
            let sequential: f64 = out.iter().map(|&t| t as f64).sum();
            assert!((total - sequential).abs() <= 1e-12 * sequential.abs().max(1.0));
            // The scattered form equals the per-pixel terms.
            let idx: Vec<u32> = (start..start + len).rev().map(|i| i as u32).collect();
            let dg: Vec<f32> = idx.iter().map(|&i| ds[i as usize]).collect();
            let og: Vec<f32> = idx.iter().map(|&i| os[i as usize]).collect();
            let mut at = vec![f32::NAN; len];
            frame.log_terms_at(&idx, &dg, &og, &mut at);
            for (j, &i) in idx.iter().enumerate() {
                let i = i as usize;
                assert_eq!(
                    at[j].to_bits(),
                    frame.log_term(i, ds[i], os[i]).to_bits(),
                    "at {i}"
                );
            }
            // The posterior row equals the per-pixel posterior.
            let mut post = os[span.clone()].to_vec();
            frame.posterior_row(start, &ds[span], &mut post);
            for (j, &p) in post.iter().enumerate() {
                let i = start + j;
                let want = frame.ratios(i, ds[i]).map_or(os[i], |r| r.posterior(os[i]));
                assert_eq!(p.to_bits(), want.to_bits(), "posterior {i}");
            }
            assert!(out.contains(&0.0) && out.iter().any(|&t| t != 0.0));
        }
    }

    /// Whether the AVX2 halves of the scalar-vs-AVX2 tests below can run on
    /// this CPU; says so on stderr when they cannot (the scalar halves
    /// still run and are checked against the per-pixel terms).
    #[cfg(target_arch = "x86_64")]
    fn avx2_or_skip(test: &str) -> bool {
        let ok = std::arch::is_x86_feature_detected!("avx2");
        if !ok {
            eprintln!("{test}: this CPU has no AVX2, the AVX2 half is skipped");
        }
        ok
    }

    /// Inputs for the kernel tests: a 37×9 frame (333 pixels) whose
    /// observations include no reading (0), NaN, negative and beyond
    /// `max_depth`, with a run of 40 pixels without any; rendered depths
    /// that include no surface (∞), NaN, 0, −0 and negative, with a run of
    /// 40 pixels with no surface (whole 16-pixel chunks that do not take
    /// part), near and far from the observation; occlusion probabilities
    /// that include 0 and 1.
    fn kernel_inputs() -> (FrameTerms, Vec<f32>, Vec<f32>) {
        let (w, h) = (37, 9);
        let n = w * h;
        let ys: Vec<f32> = (0..n)
            .map(|i| match (i, i % 19) {
                (200..240, _) => 0.0,
                (_, 3) => 0.0,
                (_, 7) => f32::NAN,
                (_, 11) => 7.5,
                (_, 13) => -1.0,
                _ => 0.4 + 0.037 * (i % 97) as f32,
            })
            .collect();
        let ds: Vec<f32> = (0..n)
            .map(|i| match (i, i % 23) {
                (60..100, _) => f32::INFINITY,
                (_, 2) => f32::INFINITY,
                (_, 5) => f32::NAN,
                (_, 9) => 0.0,
                (_, 14) => -0.5,
                (_, 17) => -0.0,
                _ if i % 5 == 1 => 0.3 + 0.011 * i as f32,
                _ => ys[i] + 0.003 * ((i % 11) as f32 - 5.0),
            })
            .collect();
        let os: Vec<f32> = (0..n)
            .map(|i| match i % 7 {
                0 => 0.0,
                1 => 1.0,
                _ => (i % 13) as f32 / 13.0,
            })
            .collect();
        let frame = FrameTerms::new(&PixelModel::default(), &TermTables::default(), w, h, &ys);
        (frame, ds, os)
    }

    /// `(start, len)` spans of the kernel tests' frame: every length from 0
    /// to 49 (so every remainder modulo 8 and 16) at several offsets, and
    /// long spans up to the whole frame.
    fn kernel_spans(n: usize) -> Vec<(usize, usize)> {
        let mut spans: Vec<_> = [0usize, 1, 7, 58, 197]
            .into_iter()
            .flat_map(|s| (0..50).map(move |len| (s, len)))
            .collect();
        spans.extend([
            (0, n),
            (3, n - 3),
            (1, 100),
            (60, 40),
            (55, 161),
            (200, 133),
        ]);
        spans
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn log_terms_row_scalar_and_avx2_paths_agree_bit_for_bit() {
        let (frame, ds, os) = kernel_inputs();
        let n = ds.len();
        #[cfg(target_arch = "x86_64")]
        let avx2 = avx2_or_skip("log_terms_row_scalar_and_avx2_paths_agree_bit_for_bit");
        let (mut zeros, mut nonzeros) = (0, 0);
        for (start, len) in kernel_spans(n) {
            let r = start..start + len;
            let mut scalar = vec![f32::NAN; len];
            let sum = frame.log_terms_row_impl::<false>(
                start,
                &ds[r.clone()],
                &os[r.clone()],
                &mut scalar,
            );
            for (j, &t) in scalar.iter().enumerate() {
                let i = start + j;
                let want = frame.log_term(i, ds[i], os[i]);
                assert_eq!(t.to_bits(), want.to_bits(), "scalar, pixel {i}");
                if t == 0.0 {
                    zeros += 1;
                } else {
                    nonzeros += 1;
                }
            }
            assert_eq!(
                sum.to_bits(),
                lane_sum(&scalar).to_bits(),
                "scalar sum {start}+{len}"
            );
            #[cfg(target_arch = "x86_64")]
            if avx2 {
                let mut vector = vec![f32::NAN; len];
                // SAFETY: the CPU has AVX2 (`avx2_or_skip`).
                let vsum = unsafe {
                    frame.log_terms_row_avx2(start, &ds[r.clone()], &os[r.clone()], &mut vector)
                };
                assert_eq!(bits(&vector), bits(&scalar), "avx2 terms {start}+{len}");
                assert_eq!(vsum.to_bits(), sum.to_bits(), "avx2 sum {start}+{len}");
            }
        }
        assert!(
            zeros > 0 && nonzeros > 0,
            "{zeros} zero and {nonzeros} non-zero terms"
        );
    }

    #[test]
    fn log_terms_at_scalar_and_avx2_paths_agree_bit_for_bit() {
        let (frame, ds, os) = kernel_inputs();
        let n = ds.len();
        #[cfg(target_arch = "x86_64")]
        let avx2 = avx2_or_skip("log_terms_at_scalar_and_avx2_paths_agree_bit_for_bit");
        for (start, len) in kernel_spans(n) {
            // Scattered pixels in no particular order, some repeated.
            let idx: Vec<u32> = (0..len)
                .map(|k| ((start + k * 37 + (k % 3) * k) % n) as u32)
                .collect();
            let dg: Vec<f32> = idx.iter().map(|&i| ds[i as usize]).collect();
            let og: Vec<f32> = idx.iter().map(|&i| os[i as usize]).collect();
            let mut scalar = vec![f32::NAN; len];
            frame.log_terms_at_impl::<false>(&idx, &dg, &og, &mut scalar, FrameTerms::chunk_at);
            for (j, &i) in idx.iter().enumerate() {
                let i = i as usize;
                let want = frame.log_term(i, ds[i], os[i]);
                assert_eq!(scalar[j].to_bits(), want.to_bits(), "scalar, pixel {i}");
            }
            #[cfg(target_arch = "x86_64")]
            if avx2 {
                let mut vector = vec![f32::NAN; len];
                // SAFETY: the CPU has AVX2 (`avx2_or_skip`).
                unsafe { frame.log_terms_at_avx2(&idx, &dg, &og, &mut vector) };
                assert_eq!(bits(&vector), bits(&scalar), "avx2 {start}+{len}");
            }
        }
    }

    #[test]
    fn chunk_gathers_scalar_and_avx2_agree_bit_for_bit() {
        let (frame, ds, os) = kernel_inputs();
        let n = ds.len();
        #[cfg(target_arch = "x86_64")]
        let avx2 = avx2_or_skip("chunk_gathers_scalar_and_avx2_agree_bit_for_bit");
        let flat = |c: &Chunk| -> Vec<u32> {
            let mut v: Vec<u32> = c.consts.iter().flat_map(|row| bits(row)).collect();
            v.extend(bits(&c.d));
            v.extend(bits(&c.o));
            v
        };
        for m in 0..=CHUNK {
            for first in [0usize, 5, 199, n - CHUNK] {
                let idx: Vec<u32> = (0..m).map(|k| ((first + k * 29) % n) as u32).collect();
                let dg: Vec<f32> = idx.iter().map(|&i| ds[i as usize]).collect();
                let og: Vec<f32> = idx.iter().map(|&i| os[i as usize]).collect();
                let scalar = frame.chunk_at(&idx, &dg, &og);
                // The gathered constants are the pixels' (padding lanes 0).
                for (j, &i) in idx.iter().enumerate() {
                    assert_eq!(
                        scalar.consts[0][j].to_bits(),
                        frame.px.y[i as usize].to_bits()
                    );
                    assert_eq!(
                        scalar.consts[5][j].to_bits(),
                        frame.px.c_occ[i as usize].to_bits()
                    );
                }
                assert!(
                    scalar
                        .consts
                        .iter()
                        .all(|row| row[m..].iter().all(|&v| v.to_bits() == 0))
                );
                #[cfg(target_arch = "x86_64")]
                if avx2 {
                    // SAFETY: the CPU has AVX2 (`avx2_or_skip`).
                    let vector = unsafe { frame.chunk_at_avx2(&idx, &dg, &og) };
                    assert_eq!(flat(&vector), flat(&scalar), "{m} pixels from {first}");
                }
            }
        }
    }

    #[test]
    fn posterior_row_scalar_and_avx2_paths_agree_bit_for_bit() {
        let (frame, ds, os) = kernel_inputs();
        let n = ds.len();
        #[cfg(target_arch = "x86_64")]
        let avx2 = avx2_or_skip("posterior_row_scalar_and_avx2_paths_agree_bit_for_bit");
        let (mut kept, mut changed) = (0, 0);
        for (start, len) in kernel_spans(n) {
            let r = start..start + len;
            let mut scalar = os[r.clone()].to_vec();
            frame.posterior_row_impl::<false>(start, &ds[r.clone()], &mut scalar);
            for (j, &p) in scalar.iter().enumerate() {
                let i = start + j;
                let want = frame.ratios(i, ds[i]).map_or(os[i], |x| x.posterior(os[i]));
                assert_eq!(p.to_bits(), want.to_bits(), "scalar, pixel {i}");
                if p.to_bits() == os[i].to_bits() {
                    kept += 1;
                } else {
                    changed += 1;
                }
            }
            #[cfg(target_arch = "x86_64")]
            if avx2 {
                let mut vector = os[r.clone()].to_vec();
                // SAFETY: the CPU has AVX2 (`avx2_or_skip`).
                unsafe { frame.posterior_row_avx2(start, &ds[r.clone()], &mut vector) };
                assert_eq!(bits(&vector), bits(&scalar), "avx2 {start}+{len}");
            }
        }
        assert!(kept > 0 && changed > 0, "{kept} kept and {changed} changed");
    }

    #[test]
    fn erfc_pair_loads_scalar_and_avx2_agree_bit_for_bit() {
        let table = ErfcTable::new();
        let last = table.last_cell() as i32;
        #[cfg(target_arch = "x86_64")]
        let avx2 = avx2_or_skip("erfc_pair_loads_scalar_and_avx2_agree_bit_for_bit");
        // Every cell, then indices outside the table (clamped to the last
        // cell): negative ones included.
        let mut all: Vec<i32> = (0..=last).collect();
        all.extend([last + 1, last + 1000, i32::MAX, -1, -2, i32::MIN, 0, last]);
        all.resize(all.len().div_ceil(CHUNK) * CHUNK, 7);
        for c in all.chunks_exact(CHUNK) {
            let ti: [i32; CHUNK] = c.try_into().expect("16 lanes");
            let (a, b) = table.pairs_of(&ti);
            for (j, &i) in ti.iter().enumerate() {
                // `i as usize` of a negative index is beyond the table.
                let cell = if i < 0 { last } else { i.min(last) };
                let want = table.pairs[cell as usize];
                assert_eq!([a[j].to_bits(), b[j].to_bits()], bits(&want)[..], "{i}");
            }
            #[cfg(target_arch = "x86_64")]
            if avx2 {
                // SAFETY: the CPU has AVX2 (`avx2_or_skip`).
                let (va, vb) = unsafe { table.pairs_avx2(&ti) };
                assert_eq!((bits(&va), bits(&vb)), (bits(&a), bits(&b)), "{ti:?}");
            }
        }
    }

    #[test]
    fn constants_built_on_a_team_equal_the_serial_ones() {
        let m = PixelModel::default();
        let tables = TermTables::default();
        let (w, h) = (37, 29); // bands of 8 rows: the last one is short
        let ys: Vec<f32> = (0..w * h)
            .map(|i| match i % 23 {
                4 => 0.0,
                9 => f32::NAN,
                _ => 0.6 + 0.0011 * i as f32,
            })
            .collect();
        let serial = FrameTerms::new(&m, &tables, w, h, &ys);
        let team = Team::new(2);
        let parallel = FrameTerms::new_on(&m, &tables, w, h, &ys, &team);
        assert!(serial.px == parallel.px);
        assert!(serial.px.y.iter().any(|&y| y > 0.0) && serial.px.y.contains(&0.0));
    }

    #[test]
    fn fast_exp_neg_matches_exp() {
        let mut worst: f64 = 0.0;
        let mut x = 0.0f32;
        while x > -87.0 {
            let exact = (x as f64).exp();
            worst = worst.max((fast_exp_neg(x) as f64 / exact - 1.0).abs());
            x -= 0.000_731;
        }
        assert!(worst < 5e-7, "worst relative error {worst}");
        assert_eq!(fast_exp_neg(0.0), 1.0);
        // Clamped below: still a small positive normal number.
        let tiny = fast_exp_neg(-1000.0);
        assert!(tiny > 0.0 && tiny < 2e-38 && tiny.is_normal(), "{tiny}");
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
    fn normaliser_matches_the_formula() {
        let m = PixelModel::default();
        let t = FrameTerms::new(&m, &TermTables::new(&m), 1, 1, &[1.0]);
        let mut d = 0.01f32;
        while d < 20.0 {
            let exact = 1.0 / -(-(LN_2) * d as f64).exp_m1();
            // fast_exp_neg's error (≈ 2e-7 relative) is amplified by
            // 1/(λd) in 1 − e^{−λd}: ≈ 3e-5 at 1 cm; a relative error ε in
            // p_o moves a log term by at most ε.
            assert!((t.normaliser(d) as f64 / exact - 1.0).abs() < 1e-4, "{d}");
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
