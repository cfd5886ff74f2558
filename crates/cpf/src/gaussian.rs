//! Multivariate normal log-densities with their factorisations precomputed.

use nalgebra::DMatrix;

use crate::FilterError;

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// A zero-mean multivariate normal log-density `log N(r; 0, Σ)`, with Σ
/// factorised once so that each evaluation is one triangular solve (dense Σ,
/// O(D²)) or O(D) for `Σ = diag(a) + c·11ᵀ` (Sherman–Morrison).
#[derive(Debug, Clone)]
pub struct GaussianDensity {
    dim: usize,
    log_norm: f64,
    kind: Kind,
}

#[derive(Debug, Clone)]
enum Kind {
    /// Lower Cholesky factor, row-major.
    Dense { l: Vec<f64> },
    /// `Σ⁻¹ = A⁻¹ − γ A⁻¹11ᵀA⁻¹`, γ = c / (1 + c Σ 1/a_i).
    DiagPlusOnes { inv_a: Vec<f64>, gamma: f64 },
}

impl GaussianDensity {
    /// From a dense covariance; an error unless it is symmetric positive
    /// definite.
    pub fn dense(cov: &DMatrix<f64>) -> Result<Self, FilterError> {
        let d = cov.nrows();
        if d == 0 || cov.ncols() != d {
            return Err(FilterError::DimensionMismatch(format!(
                "covariance must be square and non-empty, got {}x{}",
                cov.nrows(),
                cov.ncols()
            )));
        }
        if cov.iter().any(|v| !v.is_finite()) {
            return Err(FilterError::NotPositiveDefinite(
                "covariance has a non-finite entry".into(),
            ));
        }
        let scale = cov.amax().max(1e-300);
        if (cov - cov.transpose()).amax() > 1e-12 * scale {
            return Err(FilterError::NotPositiveDefinite(
                "covariance is not symmetric".into(),
            ));
        }
        let chol = nalgebra::Cholesky::new(cov.clone()).ok_or_else(|| {
            FilterError::NotPositiveDefinite("Cholesky factorisation failed".into())
        })?;
        let lm = chol.l();
        let mut l = vec![0.0; d * d];
        let mut log_det = 0.0;
        for i in 0..d {
            for j in 0..=i {
                l[i * d + j] = lm[(i, j)];
            }
            log_det += 2.0 * lm[(i, i)].ln();
        }
        Ok(Self {
            dim: d,
            log_norm: -0.5 * (d as f64 * LN_2PI + log_det),
            kind: Kind::Dense { l },
        })
    }

    /// For `Σ = diag(a) + c·11ᵀ` (e.g. the equicorrelated `(1−ρ)I + ρ11ᵀ`,
    /// plus a diagonal); an error unless Σ is positive definite
    /// (all `a_i > 0` and `1 + c Σ 1/a_i > 0`).
    pub fn diag_plus_ones(a: &[f64], c: f64) -> Result<Self, FilterError> {
        let d = a.len();
        if d == 0 {
            return Err(FilterError::DimensionMismatch("empty covariance".into()));
        }
        if !c.is_finite() || a.iter().any(|&v| !(v > 0.0 && v.is_finite())) {
            return Err(FilterError::NotPositiveDefinite(
                "diagonal part must be positive and finite".into(),
            ));
        }
        let inv_a: Vec<f64> = a.iter().map(|v| 1.0 / v).collect();
        let s: f64 = inv_a.iter().sum();
        let denom = 1.0 + c * s;
        if denom <= 1e-12 {
            return Err(FilterError::NotPositiveDefinite(format!(
                "1 + c·Σ1/a = {denom} is not positive"
            )));
        }
        let log_det = a.iter().map(|v| v.ln()).sum::<f64>() + denom.ln();
        Ok(Self {
            dim: d,
            log_norm: -0.5 * (d as f64 * LN_2PI + log_det),
            kind: Kind::DiagPlusOnes {
                inv_a,
                gamma: c / denom,
            },
        })
    }

    /// The dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// `log N(y − x; 0, Σ)`. `scratch` is reused between calls (no
    /// allocation once it has grown to D).
    pub fn log_pdf_diff(&self, y: &[f64], x: &[f64], scratch: &mut Vec<f64>) -> f64 {
        debug_assert_eq!(y.len(), self.dim);
        debug_assert_eq!(x.len(), self.dim);
        let d = self.dim;
        let quad = match &self.kind {
            Kind::DiagPlusOnes { inv_a, gamma } => {
                let mut q = 0.0;
                let mut s = 0.0;
                for k in 0..d {
                    let r = y[k] - x[k];
                    let ri = r * inv_a[k];
                    q += r * ri;
                    s += ri;
                }
                q - gamma * s * s
            }
            Kind::Dense { l } => {
                scratch.clear();
                scratch.resize(d, 0.0);
                let mut q = 0.0;
                for i in 0..d {
                    let row = &l[i * d..i * d + i];
                    let mut acc = y[i] - x[i];
                    for (lij, zj) in row.iter().zip(scratch.iter()) {
                        acc -= lij * zj;
                    }
                    let zi = acc / l[i * d + i];
                    scratch[i] = zi;
                    q += zi * zi;
                }
                q
            }
        };
        self.log_norm - 0.5 * quad
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn structured_matches_dense() {
        let d = 5;
        let a = [0.7, 1.7, 0.7, 1.7, 1.7];
        let c = 0.3;
        let mut cov = DMatrix::from_element(d, d, c);
        for i in 0..d {
            cov[(i, i)] += a[i];
        }
        let g1 = GaussianDensity::dense(&cov).unwrap();
        let g2 = GaussianDensity::diag_plus_ones(&a, c).unwrap();
        let y = [0.3, -1.2, 2.0, 0.1, 0.0];
        let x = [0.0, 0.5, 1.0, -0.4, 0.2];
        let mut s = Vec::new();
        let (l1, l2) = (
            g1.log_pdf_diff(&y, &x, &mut s),
            g2.log_pdf_diff(&y, &x, &mut s),
        );
        assert!((l1 - l2).abs() < 1e-12, "{l1} vs {l2}");
        // Against the textbook formula in 1-D.
        let g = GaussianDensity::dense(&DMatrix::from_element(1, 1, 4.0)).unwrap();
        let v = g.log_pdf_diff(&[3.0], &[1.0], &mut s);
        let expect = -0.5 * (2.0 * std::f64::consts::PI * 4.0).ln() - 0.5 * 4.0 / 4.0;
        assert!((v - expect).abs() < 1e-12);
    }

    #[test]
    fn rejects_non_positive_definite() {
        assert!(GaussianDensity::diag_plus_ones(&[0.5, 0.5, 0.5], -0.25).is_err());
        assert!(GaussianDensity::diag_plus_ones(&[0.0, 1.0], 0.1).is_err());
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(GaussianDensity::dense(&m).is_err());
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]);
        assert!(GaussianDensity::dense(&m).is_err());
    }
}
