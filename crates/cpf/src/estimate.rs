//! Weighted estimates for vector states.

use nalgebra::{DMatrix, DVector};

/// `Σ w_i x_i` for states viewed as `&[f64]` of one common length, with
/// normalised weights `w`. Panics if lengths disagree (a programming error).
pub fn weighted_mean<S: AsRef<[f64]>>(states: &[S], w: &[f64]) -> DVector<f64> {
    assert_eq!(states.len(), w.len(), "weighted_mean: length mismatch");
    let d = states.first().map_or(0, |s| s.as_ref().len());
    let mut mean = DVector::zeros(d);
    for (s, &wi) in states.iter().zip(w) {
        if wi == 0.0 {
            continue;
        }
        for (m, &x) in mean.iter_mut().zip(s.as_ref()) {
            *m += wi * x;
        }
    }
    mean
}

/// `Σ w_i (x_i − m)(x_i − m)ᵀ` with normalised weights `w` (the weighted
/// second central moment; no small-sample correction).
pub fn weighted_covariance<S: AsRef<[f64]>>(states: &[S], w: &[f64]) -> DMatrix<f64> {
    let mean = weighted_mean(states, w);
    let d = mean.len();
    let mut cov = DMatrix::zeros(d, d);
    let mut r = DVector::zeros(d);
    for (s, &wi) in states.iter().zip(w) {
        if wi == 0.0 {
            continue;
        }
        for (k, &x) in s.as_ref().iter().enumerate() {
            r[k] = x - mean[k];
        }
        cov.ger(wi, &r, &r, 1.0);
    }
    cov
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_covariance_of_two_points() {
        let s = vec![vec![0.0, 0.0], vec![2.0, 4.0]];
        let w = [0.5, 0.5];
        let m = weighted_mean(&s, &w);
        assert_eq!(m.as_slice(), &[1.0, 2.0]);
        let c = weighted_covariance(&s, &w);
        assert!((c[(0, 0)] - 1.0).abs() < 1e-12);
        assert!((c[(0, 1)] - 2.0).abs() < 1e-12);
        assert!((c[(1, 1)] - 4.0).abs() < 1e-12);
    }
}
