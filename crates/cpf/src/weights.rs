//! Log-space weight arithmetic: log-sum-exp, normalisation, effective sample
//! size and the Kullback–Leibler divergence to the uniform distribution.

/// `log Σ exp(x_i)`, computed stably. Returns −∞ for an empty slice or when
/// every entry is −∞; NaN entries must have been removed by the caller.
pub fn log_sum_exp(x: &[f64]) -> f64 {
    let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return f64::NEG_INFINITY;
    }
    if max == f64::INFINITY {
        return f64::INFINITY;
    }
    max + x.iter().map(|&v| (v - max).exp()).sum::<f64>().ln()
}

/// Writes the normalised weights `exp(log_w_i − LSE)` into `out` and returns
/// the log-sum-exp. When every log-weight is −∞, `out` is left uniform and
/// −∞ is returned (the caller decides what that means).
pub fn normalize(log_w: &[f64], out: &mut [f64]) -> f64 {
    assert_eq!(log_w.len(), out.len(), "normalize: length mismatch");
    let lse = log_sum_exp(log_w);
    if !lse.is_finite() {
        let u = 1.0 / out.len().max(1) as f64;
        out.fill(u);
        return lse;
    }
    for (o, &l) in out.iter_mut().zip(log_w) {
        *o = (l - lse).exp();
    }
    lse
}

/// Effective sample size `1 / Σ w_i²` of normalised weights (between 1 and N).
pub fn ess(w: &[f64]) -> f64 {
    let s: f64 = w.iter().map(|v| v * v).sum();
    if s > 0.0 { 1.0 / s } else { 0.0 }
}

/// Shannon entropy `H(w) = −Σ w_i log w_i` of normalised weights (0·log 0 = 0).
pub fn entropy(w: &[f64]) -> f64 {
    -w.iter()
        .filter(|&&v| v > 0.0)
        .map(|&v| v * v.ln())
        .sum::<f64>()
}

/// `KL(w ‖ uniform) = log N − H(w)`: 0 for uniform weights, `log N` when one
/// particle holds all the weight. The authors resampled when this exceeds 2.0.
pub fn kl_to_uniform(w: &[f64]) -> f64 {
    if w.is_empty() {
        return 0.0;
    }
    ((w.len() as f64).ln() - entropy(w)).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lse_is_stable_for_large_values() {
        let x = [1000.0, 1000.0];
        assert!((log_sum_exp(&x) - (1000.0 + 2f64.ln())).abs() < 1e-12);
        assert_eq!(log_sum_exp(&[f64::NEG_INFINITY; 3]), f64::NEG_INFINITY);
        assert_eq!(log_sum_exp(&[]), f64::NEG_INFINITY);
    }

    #[test]
    fn normalised_weights_sum_to_one_and_diagnostics() {
        let lw = [-1.0, -2.0, f64::NEG_INFINITY, -0.5];
        let mut w = [0.0; 4];
        normalize(&lw, &mut w);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(w[2], 0.0);
        let u = [0.25; 4];
        assert!((ess(&u) - 4.0).abs() < 1e-12);
        assert!(kl_to_uniform(&u).abs() < 1e-12);
        let d = [1.0, 0.0, 0.0, 0.0];
        assert!((ess(&d) - 1.0).abs() < 1e-12);
        assert!((kl_to_uniform(&d) - 4f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn all_neg_inf_normalises_to_uniform() {
        let mut w = [0.0; 3];
        assert_eq!(
            normalize(&[f64::NEG_INFINITY; 3], &mut w),
            f64::NEG_INFINITY
        );
        assert!(w.iter().all(|&v| (v - 1.0 / 3.0).abs() < 1e-15));
    }
}
