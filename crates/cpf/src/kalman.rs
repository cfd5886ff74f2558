//! The Kalman filter: the exact posterior for linear-Gaussian models, used as
//! the reference the particle filters are measured against.

use nalgebra::{DMatrix, DVector};

use crate::FilterError;

/// A Gaussian belief `N(mean, cov)` updated by the Kalman recursions for
/// `x' = F x + w, w ~ N(0, W)` and `y = H x + e, e ~ N(0, R)`.
#[derive(Debug, Clone, PartialEq)]
pub struct KalmanFilter {
    /// Posterior mean.
    pub mean: DVector<f64>,
    /// Posterior covariance.
    pub cov: DMatrix<f64>,
}

impl KalmanFilter {
    /// A belief with the given mean and covariance.
    pub fn new(mean: DVector<f64>, cov: DMatrix<f64>) -> Result<Self, FilterError> {
        let d = mean.len();
        if cov.nrows() != d || cov.ncols() != d {
            return Err(FilterError::DimensionMismatch(format!(
                "mean has {d} entries but covariance is {}x{}",
                cov.nrows(),
                cov.ncols()
            )));
        }
        Ok(Self { mean, cov })
    }

    /// Prediction: `m ← F m`, `P ← F P Fᵀ + W`.
    pub fn predict(&mut self, f: &DMatrix<f64>, w: &DMatrix<f64>) {
        self.mean = f * &self.mean;
        self.cov = f * &self.cov * f.transpose() + w;
    }

    /// Prediction for the random walk `F = I`, `W = I`: `P ← P + I`.
    pub fn predict_random_walk(&mut self) {
        for k in 0..self.mean.len() {
            self.cov[(k, k)] += 1.0;
        }
    }

    /// Measurement update with `y = H x + e, e ~ N(0, R)`; returns the
    /// log-likelihood `log N(y; H m, H P Hᵀ + R)` of the measurement.
    pub fn update(
        &mut self,
        h: &DMatrix<f64>,
        r: &DMatrix<f64>,
        y: &DVector<f64>,
    ) -> Result<f64, FilterError> {
        if h.ncols() != self.mean.len() || h.nrows() != y.len() || r.shape() != (y.len(), y.len()) {
            return Err(FilterError::DimensionMismatch(
                "Kalman update: H, R and y do not agree with the state".into(),
            ));
        }
        let innovation = y - h * &self.mean;
        let s = h * &self.cov * h.transpose() + r;
        let chol = nalgebra::Cholesky::new(s.clone())
            .ok_or_else(|| FilterError::NotPositiveDefinite("innovation covariance".into()))?;
        // K = P Hᵀ S⁻¹  ⇔  S Kᵀ = H P.
        let ph = &self.cov * h.transpose();
        let kt = chol.solve(&ph.transpose());
        let k = kt.transpose();
        let sol = chol.solve(&innovation);
        let log_det: f64 = (0..s.nrows()).map(|i| 2.0 * chol.l()[(i, i)].ln()).sum();
        let n = y.len() as f64;
        let ll = -0.5 * (n * (2.0 * std::f64::consts::PI).ln() + log_det + innovation.dot(&sol));
        self.mean += &k * innovation;
        let eye = DMatrix::<f64>::identity(self.mean.len(), self.mean.len());
        self.cov = (eye - &k * h) * &self.cov;
        self.cov = (&self.cov + self.cov.transpose()) * 0.5;
        Ok(ll)
    }

    /// One step of the random walk observed directly: predict with `P + I`,
    /// update with `H = I`, `R = q`.
    pub fn step_random_walk(&mut self, q: &DMatrix<f64>, y: &[f64]) -> Result<f64, FilterError> {
        self.predict_random_walk();
        let d = self.mean.len();
        let h = DMatrix::<f64>::identity(d, d);
        self.update(&h, q, &DVector::from_column_slice(y))
    }
}
