//! Log-space weight arithmetic: normalisation (log-sum-exp, effective sample
//! size and the Kullback–Leibler divergence to the uniform distribution in
//! one pass, as the filter uses it), and ESS and KL of given weights.

/// What one normalisation of the log-weights measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalised {
    /// `log Σ exp(log_w_i)` before normalisation: the block's contribution
    /// to the log evidence.
    pub log_sum: f64,
    /// Effective sample size `1 / Σ w_i²` of the normalised weights.
    pub ess: f64,
    /// `KL(w ‖ uniform) = log N − H(w)` of the normalised weights.
    pub kl: f64,
}

/// Normalises log-weights in place (`log_w_i −= LSE`) and writes the
/// normalised weights `exp(log_w_i)` into `w`, with one `exp` per entry
/// (`w = exp(lw − max) / Σ`); returns the log-sum-exp, ESS and KL to the
/// uniform distribution, computed in the same pass (`H = −Σ w·log w` from
/// the normalised log-weights, no logarithm per entry).
///
/// When the log-sum-exp is not finite (every log-weight −∞, or a +∞),
/// both slices are left uniform and `None` is returned: the caller decides
/// what a degenerate step means. NaN entries must have been removed by the
/// caller.
#[inline]
pub fn normalize(log_w: &mut [f64], w: &mut [f64]) -> Option<Normalised> {
    assert_eq!(log_w.len(), w.len(), "normalize: length mismatch");
    let n = log_w.len();
    let max = log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut sum = 0.0;
    if max.is_finite() {
        for (lw, w) in log_w.iter().zip(w.iter_mut()) {
            *w = (lw - max).exp();
            sum += *w;
        }
    }
    let lse = max + sum.ln();
    if !lse.is_finite() {
        log_w.fill(-(n.max(1) as f64).ln());
        w.fill(1.0 / n.max(1) as f64);
        return None;
    }
    let inv = 1.0 / sum;
    let (mut sq, mut h) = (0.0, 0.0);
    for (lw, w) in log_w.iter_mut().zip(w.iter_mut()) {
        *lw -= lse;
        *w *= inv;
        sq += *w * *w;
        if *w > 0.0 {
            h -= *w * *lw;
        }
    }
    Some(Normalised {
        log_sum: lse,
        ess: 1.0 / sq,
        kl: ((n as f64).ln() - h).max(0.0),
    })
}

/// Effective sample size `1 / Σ w_i²` of normalised weights (between 1 and N).
pub fn ess(w: &[f64]) -> f64 {
    let s: f64 = w.iter().map(|v| v * v).sum();
    if s > 0.0 { 1.0 / s } else { 0.0 }
}

/// `KL(w ‖ uniform) = log N − H(w)` with `H(w) = −Σ w_i log w_i`
/// (0·log 0 = 0): 0 for uniform weights, `log N` when one particle holds
/// all the weight. The authors resampled when this exceeds 2.0.
pub fn kl_to_uniform(w: &[f64]) -> f64 {
    if w.is_empty() {
        return 0.0;
    }
    let entropy = -w
        .iter()
        .filter(|&&v| v > 0.0)
        .map(|&v| v * v.ln())
        .sum::<f64>();
    ((w.len() as f64).ln() - entropy).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalisation_is_stable_for_large_values() {
        let mut lw = [1000.0, 1000.0];
        let mut w = [0.0; 2];
        let n = normalize(&mut lw, &mut w).unwrap();
        assert!((n.log_sum - (1000.0 + 2f64.ln())).abs() < 1e-12);
        assert!((n.ess - 2.0).abs() < 1e-12);
        assert!(n.kl.abs() < 1e-12);
        assert!((lw[0] + 2f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn normalised_weights_sum_to_one_and_diagnostics() {
        let mut lw = [-1.0, -2.0, f64::NEG_INFINITY, -0.5];
        let mut w = [0.0; 4];
        let n = normalize(&mut lw, &mut w).unwrap();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(w[2], 0.0);
        // The fused pass agrees with the diagnostics of the weights alone.
        assert!((n.ess - ess(&w)).abs() < 1e-12);
        assert!((n.kl - kl_to_uniform(&w)).abs() < 1e-12);
        let u = [0.25; 4];
        assert!((ess(&u) - 4.0).abs() < 1e-12);
        assert!(kl_to_uniform(&u).abs() < 1e-12);
        let d = [1.0, 0.0, 0.0, 0.0];
        assert!((ess(&d) - 1.0).abs() < 1e-12);
        assert!((kl_to_uniform(&d) - 4f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn all_neg_inf_normalises_to_uniform() {
        let mut lw = [f64::NEG_INFINITY; 3];
        let mut w = [0.0; 3];
        assert_eq!(normalize(&mut lw, &mut w), None);
        assert!(w.iter().all(|&v| (v - 1.0 / 3.0).abs() < 1e-15));
        assert!(lw.iter().all(|&v| (v + 3f64.ln()).abs() < 1e-15));
    }
}
