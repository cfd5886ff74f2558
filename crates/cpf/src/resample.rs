//! Resampling schemes (plain O(N) functions of normalised weights) and the
//! adaptive criteria that decide when to resample.
//!
//! Every scheme writes ancestor indices into `out` (one per offspring; `out`
//! may be longer or shorter than `weights`). Ancestors come out in ascending
//! order. Weights need not sum exactly to 1 (they are rescaled by their sum),
//! but must be finite, non-negative and not all zero.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, Exp1};

use crate::FilterError;

/// Which resampling scheme to use. All are unbiased: the expected number of
/// copies of particle i is `M·w_i`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scheme {
    /// M independent draws from the weights (the authors' choice).
    #[default]
    Multinomial,
    /// One uniform offset, M evenly spaced points: lowest variance in practice.
    Systematic,
    /// One uniform per stratum `[k/M, (k+1)/M)`.
    Stratified,
    /// `floor(M·w_i)` copies deterministically, the rest multinomially on the
    /// residuals `M·w_i − floor(M·w_i)`.
    Residual,
}

impl Scheme {
    /// Every scheme, in a fixed order (for benches and tests).
    pub const ALL: [Scheme; 4] = [
        Scheme::Multinomial,
        Scheme::Systematic,
        Scheme::Stratified,
        Scheme::Residual,
    ];

    /// Lower-case name: `multinomial`, `systematic`, `stratified`, `residual`.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Multinomial => "multinomial",
            Scheme::Systematic => "systematic",
            Scheme::Stratified => "stratified",
            Scheme::Residual => "residual",
        }
    }

    /// Draws `out.len()` ancestors from `weights` with this scheme.
    pub fn resample<R: Rng + ?Sized>(self, weights: &[f64], rng: &mut R, out: &mut [usize]) {
        match self {
            Scheme::Multinomial => multinomial(weights, rng, out),
            Scheme::Systematic => systematic(weights, rng, out),
            Scheme::Stratified => stratified(weights, rng, out),
            Scheme::Residual => residual(weights, rng, out),
        }
    }
}

impl std::fmt::Display for Scheme {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Scheme {
    type Err = FilterError;

    /// Parses a [`Scheme::name`].
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Scheme::ALL
            .into_iter()
            .find(|k| k.name() == s.trim())
            .ok_or_else(|| {
                FilterError::InvalidParameter(format!(
                    "unknown resampling scheme {s:?} (expected multinomial, systematic, stratified or residual)"
                ))
            })
    }
}

/// Assigns each point (ascending, in `[0, total)`) to the weight interval it
/// falls in: one merge pass, O(N + M).
fn assign_sorted(weights: &[f64], points: impl Iterator<Item = f64>, out: &mut [usize]) {
    let n = weights.len();
    assert!(n > 0, "resampling needs at least one weight");
    let mut i = 0;
    let mut cum = weights[0];
    for (slot, p) in out.iter_mut().zip(points) {
        while p >= cum && i + 1 < n {
            i += 1;
            cum += weights[i];
        }
        *slot = i;
    }
}

fn total(weights: &[f64]) -> f64 {
    let t: f64 = weights.iter().sum();
    assert!(
        t > 0.0 && t.is_finite(),
        "resampling weights must be finite with a positive sum"
    );
    t
}

/// Multinomial resampling in O(N + M): sorted uniforms from normalised
/// cumulative exponential spacings, then one merge pass.
pub fn multinomial<R: Rng + ?Sized>(weights: &[f64], rng: &mut R, out: &mut [usize]) {
    let t = total(weights);
    let m = out.len();
    if m == 0 {
        return;
    }
    // Spacings E_1..E_{M+1}; U_(k) = (E_1+…+E_k) / (E_1+…+E_{M+1}).
    let mut cum = Vec::with_capacity(m);
    let mut s = 0.0;
    for _ in 0..m {
        let e: f64 = Exp1.sample(rng);
        s += e;
        cum.push(s);
    }
    let e: f64 = Exp1.sample(rng);
    let scale = t / (s + e);
    assign_sorted(weights, cum.iter().map(|&c| c * scale), out);
}

/// Systematic resampling: points `(k + u)/M` with one `u ~ U[0,1)`.
pub fn systematic<R: Rng + ?Sized>(weights: &[f64], rng: &mut R, out: &mut [usize]) {
    let t = total(weights);
    let m = out.len() as f64;
    let u: f64 = rng.random();
    assign_sorted(weights, (0..out.len()).map(|k| (k as f64 + u) / m * t), out);
}

/// Stratified resampling: points `(k + u_k)/M` with independent `u_k ~ U[0,1)`.
pub fn stratified<R: Rng + ?Sized>(weights: &[f64], rng: &mut R, out: &mut [usize]) {
    let t = total(weights);
    let m = out.len() as f64;
    let points: Vec<f64> = (0..out.len())
        .map(|k| (k as f64 + rng.random::<f64>()) / m * t)
        .collect();
    assign_sorted(weights, points.into_iter(), out);
}

/// Residual resampling: `floor(M·w_i)` deterministic copies, the remaining
/// `R` offspring drawn multinomially from the residuals `M·w_i − floor(M·w_i)`.
pub fn residual<R: Rng + ?Sized>(weights: &[f64], rng: &mut R, out: &mut [usize]) {
    let t = total(weights);
    let m = out.len();
    let mut residuals = Vec::with_capacity(weights.len());
    let mut k = 0;
    for (i, &w) in weights.iter().enumerate() {
        let expected = m as f64 * w / t;
        let copies = (expected.floor() as usize).min(m - k);
        out[k..k + copies].fill(i);
        k += copies;
        residuals.push((expected - copies as f64).max(0.0));
    }
    let rest = m - k;
    if rest > 0 {
        if residuals.iter().sum::<f64>() > 0.0 {
            multinomial(&residuals, rng, &mut out[k..]);
        } else {
            // Only reachable through rounding: fall back on the weights.
            multinomial(weights, rng, &mut out[k..]);
        }
        out.sort_unstable();
    }
}

/// When to resample after a block's weight update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Criterion {
    /// After every block.
    Always,
    /// Never (the CPF then gives exactly the bootstrap PF's weights).
    Never,
    /// When the effective sample size falls below `ratio · N`, ratio in (0, 1].
    EssBelow(f64),
    /// When `KL(w ‖ uniform) = log N − H(w)` exceeds the threshold (> 0). The
    /// authors' tracker used 2.0 with multinomial resampling (the default).
    KlAbove(f64),
}

impl Default for Criterion {
    /// The authors' default: `KlAbove(2.0)`.
    fn default() -> Self {
        Criterion::KlAbove(2.0)
    }
}

impl Criterion {
    /// Checks the parameter's domain.
    pub fn validate(self) -> Result<(), FilterError> {
        match self {
            Criterion::EssBelow(r) if !(r > 0.0 && r <= 1.0) => Err(FilterError::InvalidParameter(
                format!("ESS ratio must be in (0, 1], got {r}"),
            )),
            Criterion::KlAbove(t) if !(t > 0.0 && t.is_finite()) => Err(
                FilterError::InvalidParameter(format!("KL threshold must be > 0, got {t}")),
            ),
            _ => Ok(()),
        }
    }

    /// Whether normalised weights `w` (with diagnostics `ess` and `kl`) call
    /// for resampling.
    pub fn should_resample(self, n: usize, ess: f64, kl: f64) -> bool {
        match self {
            Criterion::Always => true,
            Criterion::Never => false,
            Criterion::EssBelow(r) => ess < r * n as f64,
            Criterion::KlAbove(t) => kl > t,
        }
    }
}

impl std::fmt::Display for Criterion {
    /// The form [`FromStr`](std::str::FromStr) reads: `always`, `never`,
    /// `ess:R`, `kl:T`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Criterion::Always => f.write_str("always"),
            Criterion::Never => f.write_str("never"),
            Criterion::EssBelow(r) => write!(f, "ess:{r}"),
            Criterion::KlAbove(t) => write!(f, "kl:{t}"),
        }
    }
}

impl std::str::FromStr for Criterion {
    type Err = FilterError;

    /// Parses `always`, `never`, `ess:R` (resample when ESS < R·N, R in
    /// (0, 1]) or `kl:T` (when KL(w ‖ uniform) > T, T > 0), and validates
    /// the number.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let bad = || {
            FilterError::InvalidParameter(format!(
                "cannot read the resampling criterion {s:?} (expected always, never, ess:R or kl:T, e.g. ess:0.5 or kl:2)"
            ))
        };
        let c = match s {
            "always" => Criterion::Always,
            "never" => Criterion::Never,
            _ => {
                let (kind, value) = s.split_once(':').ok_or_else(bad)?;
                let v: f64 = value.trim().parse().map_err(|_| bad())?;
                match kind.trim() {
                    "ess" => Criterion::EssBelow(v),
                    "kl" => Criterion::KlAbove(v),
                    _ => return Err(bad()),
                }
            }
        };
        c.validate()?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Expected copies = N·w: the mean count over many trials must lie within
    /// 5 standard errors (per-trial std of a count is at most sqrt(N w (1-w))
    /// for multinomial, smaller for the others).
    #[test]
    fn every_scheme_is_unbiased() {
        let w = [0.37, 0.01, 0.2, 0.0, 0.05, 0.123, 0.247];
        let t: f64 = w.iter().sum();
        let n = 50;
        let trials = 20_000;
        for scheme in Scheme::ALL {
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            let mut counts = vec![0u64; w.len()];
            let mut out = vec![0usize; n];
            for _ in 0..trials {
                scheme.resample(&w, &mut rng, &mut out);
                assert!(
                    out.windows(2).all(|p| p[0] <= p[1]),
                    "{scheme:?} not sorted"
                );
                for &a in &out {
                    counts[a] += 1;
                }
            }
            for (i, &c) in counts.iter().enumerate() {
                let p = w[i] / t;
                let expected = n as f64 * p;
                let mean = c as f64 / trials as f64;
                let se = (n as f64 * p * (1.0 - p) / trials as f64).sqrt();
                assert!(
                    (mean - expected).abs() <= 5.0 * se + 1e-12,
                    "{scheme:?}: particle {i}: mean copies {mean}, expected {expected} (se {se})"
                );
                if w[i] == 0.0 {
                    assert_eq!(c, 0, "{scheme:?} copied a zero-weight particle");
                }
            }
        }
    }

    #[test]
    fn low_variance_schemes_respect_floor_and_ceil() {
        let w = [0.5, 0.3, 0.2];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut out = [0usize; 10];
        for scheme in [Scheme::Systematic, Scheme::Residual] {
            for _ in 0..100 {
                scheme.resample(&w, &mut rng, &mut out);
                for (i, &wi) in w.iter().enumerate() {
                    let c = out.iter().filter(|&&a| a == i).count() as f64;
                    assert!(c >= (10.0 * wi).floor() - 1e-9 && c <= (10.0 * wi).ceil() + 1e-9);
                }
            }
        }
    }

    #[test]
    fn names_parse_back() {
        for k in Scheme::ALL {
            assert_eq!(k.name().parse::<Scheme>().unwrap(), k);
            assert_eq!(k.to_string(), k.name());
        }
        assert!("Systematic".parse::<Scheme>().is_err());
        for c in [
            Criterion::Always,
            Criterion::Never,
            Criterion::EssBelow(0.5),
            Criterion::KlAbove(2.3),
        ] {
            assert_eq!(c.to_string().parse::<Criterion>().unwrap(), c);
        }
        assert_eq!(
            "kl:2".parse::<Criterion>().unwrap(),
            Criterion::KlAbove(2.0)
        );
        for bad in [
            "ess:0",
            "ess:1.5",
            "kl:-1",
            "kl:nan",
            "kl",
            "ess:x",
            "sometimes",
            "foo:1",
        ] {
            assert!(bad.parse::<Criterion>().is_err(), "{bad} parsed");
        }
    }

    #[test]
    fn criteria() {
        assert!(Criterion::Always.should_resample(10, 10.0, 0.0));
        assert!(!Criterion::Never.should_resample(10, 1.0, 5.0));
        assert!(Criterion::EssBelow(0.5).should_resample(10, 4.9, 0.0));
        assert!(!Criterion::EssBelow(0.5).should_resample(10, 5.1, 0.0));
        assert!(Criterion::KlAbove(2.0).should_resample(10, 1.0, 2.1));
        assert!(Criterion::default().should_resample(10, 1.0, 2.1));
        assert!(!Criterion::default().should_resample(10, 1.0, 1.9));
        assert!(Criterion::EssBelow(0.0).validate().is_err());
        assert!(Criterion::KlAbove(f64::NAN).validate().is_err());
        assert!(Criterion::EssBelow(1.0).validate().is_ok());
    }
}
