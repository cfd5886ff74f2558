//! The paper's linear-Gaussian test model: a Gaussian random walk observed
//! with correlated Gaussian noise,
//! `x_t = x_{t−1} + v_t, v_t ~ N(0, I_D)`, `y_t ~ N(x_t, Q)`.
//!
//! Two partial likelihoods for the CPF's blocks:
//! * [`PartialLikelihood::Dirac`]: the not-yet-sampled noise coordinates are
//!   set to 0 and the particle is scored with `N(y; x, Q)`;
//! * [`PartialLikelihood::Exact`]: they are integrated out analytically:
//!   `y ~ N(x_partial, Q + diag(0,…,0,1,…,1))` (1 on unsampled coordinates).
//!
//! The covariances of every block are factorised once, at construction.

use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::blocks::Blocks;
use crate::gaussian::GaussianDensity;
use crate::model::{Batch, Model};
use crate::{BoxError, FilterError};

/// How the not-yet-sampled noise coordinates enter a block's likelihood.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PartialLikelihood {
    /// Unsampled coordinates are 0 (a Dirac at the prior mean).
    Dirac,
    /// Unsampled coordinates are integrated out exactly.
    Exact,
}

/// The Gaussian random walk model (state = `Vec<f64>` of length D, no aux,
/// observation = `[f64]` of length D).
#[derive(Debug, Clone)]
pub struct RandomWalkModel {
    dim: usize,
    q: DMatrix<f64>,
    q_chol: DMatrix<f64>,
    mode: PartialLikelihood,
    /// One density per block (Exact) or a single one (Dirac).
    densities: Vec<GaussianDensity>,
    /// The sampled masks the densities were built for (Exact only).
    masks: Vec<Vec<bool>>,
    parallel: bool,
}

impl RandomWalkModel {
    /// A model with a dense observation covariance `q` (symmetric positive
    /// definite), scoring blocks `blocks` with the given partial likelihood.
    /// Each evaluation costs one triangular solve, O(D²).
    pub fn new(
        q: DMatrix<f64>,
        mode: PartialLikelihood,
        blocks: &Blocks,
    ) -> Result<Self, FilterError> {
        let d = q.nrows();
        check_dim(d, blocks)?;
        let q_chol = cholesky(&q)?;
        let (densities, masks) = build(mode, blocks, |mask| {
            let mut c = q.clone();
            for (k, &s) in mask.iter().enumerate() {
                if !s {
                    c[(k, k)] += 1.0;
                }
            }
            GaussianDensity::dense(&c)
        })?;
        Ok(Self {
            dim: d,
            q,
            q_chol,
            mode,
            densities,
            masks,
            parallel: false,
        })
    }

    /// The paper's equicorrelated model, `Q = (1−ρ)I + ρ11ᵀ`, positive
    /// definite for ρ in (−1/(D−1), 1). Each evaluation is O(D) (the
    /// covariances are diagonal plus a constant, inverted by Sherman–Morrison).
    pub fn equicorrelated(
        dim: usize,
        rho: f64,
        mode: PartialLikelihood,
        blocks: &Blocks,
    ) -> Result<Self, FilterError> {
        check_dim(dim, blocks)?;
        let lower = if dim > 1 {
            -1.0 / (dim as f64 - 1.0)
        } else {
            f64::NEG_INFINITY
        };
        if !(rho > lower && rho < 1.0) {
            return Err(FilterError::NotPositiveDefinite(format!(
                "rho = {rho} is outside ({lower}, 1) for D = {dim}"
            )));
        }
        let mut q = DMatrix::from_element(dim, dim, rho);
        for k in 0..dim {
            q[(k, k)] = 1.0;
        }
        let q_chol = cholesky(&q)?;
        let (densities, masks) = build(mode, blocks, |mask| {
            let a: Vec<f64> = mask
                .iter()
                .map(|&s| 1.0 - rho + if s { 0.0 } else { 1.0 })
                .collect();
            GaussianDensity::diag_plus_ones(&a, rho)
        })?;
        Ok(Self {
            dim,
            q,
            q_chol,
            mode,
            densities,
            masks,
            parallel: false,
        })
    }

    /// Score particles in parallel (rayon) inside each batch call; off by
    /// default, because evaluations are cheap and the study parallelises
    /// over runs instead. Results are identical either way.
    pub fn with_parallel(mut self, parallel: bool) -> Self {
        self.parallel = parallel;
        self
    }

    /// The observation covariance Q.
    pub fn observation_cov(&self) -> &DMatrix<f64> {
        &self.q
    }

    /// The partial likelihood in use.
    pub fn mode(&self) -> PartialLikelihood {
        self.mode
    }

    /// Draws `x' = x + v`, `v ~ N(0, I)`.
    pub fn sample_transition<R: Rng + ?Sized>(&self, x: &[f64], rng: &mut R) -> Vec<f64> {
        x.iter()
            .map(|&xi| {
                let v: f64 = StandardNormal.sample(rng);
                xi + v
            })
            .collect()
    }

    /// Draws `y ~ N(x, Q)`.
    pub fn sample_observation<R: Rng + ?Sized>(&self, x: &[f64], rng: &mut R) -> Vec<f64> {
        let e: Vec<f64> = (0..self.dim).map(|_| StandardNormal.sample(rng)).collect();
        (0..self.dim)
            .map(|i| x[i] + (0..=i).map(|j| self.q_chol[(i, j)] * e[j]).sum::<f64>())
            .collect()
    }
}

fn check_dim(d: usize, blocks: &Blocks) -> Result<(), FilterError> {
    if d == 0 || d != blocks.dim() {
        return Err(FilterError::DimensionMismatch(format!(
            "model dimension {d} but blocks cover {}",
            blocks.dim()
        )));
    }
    Ok(())
}

fn cholesky(q: &DMatrix<f64>) -> Result<DMatrix<f64>, FilterError> {
    GaussianDensity::dense(q)?; // validates symmetry and definiteness
    nalgebra::Cholesky::new(q.clone())
        .map(|c| c.l())
        .ok_or_else(|| FilterError::NotPositiveDefinite("Cholesky factorisation failed".into()))
}

type Built = (Vec<GaussianDensity>, Vec<Vec<bool>>);

fn build(
    mode: PartialLikelihood,
    blocks: &Blocks,
    density: impl Fn(&[bool]) -> Result<GaussianDensity, FilterError>,
) -> Result<Built, FilterError> {
    match mode {
        PartialLikelihood::Dirac => Ok((vec![density(&vec![true; blocks.dim()])?], Vec::new())),
        PartialLikelihood::Exact => {
            let masks: Vec<Vec<bool>> = (0..blocks.len())
                .map(|b| blocks.sampled_after(b).to_vec())
                .collect();
            let d = masks.iter().map(|m| density(m)).collect::<Result<_, _>>()?;
            Ok((d, masks))
        }
    }
}

impl Model for RandomWalkModel {
    type State = Vec<f64>;
    type Aux = ();
    type Observation = [f64];

    fn noise_dim(&self) -> usize {
        self.dim
    }

    fn propagate(&self, previous: &Vec<f64>, noise: &[f64]) -> Vec<f64> {
        previous.iter().zip(noise).map(|(x, v)| x + v).collect()
    }

    fn propagate_into(&self, previous: &Vec<f64>, noise: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.extend(previous.iter().zip(noise).map(|(x, v)| x + v));
    }

    /// Coordinate `c` of the state depends on noise coordinate `c` only.
    fn propagate_block(
        &self,
        previous: &Vec<f64>,
        noise: &[f64],
        coords: &[usize],
        out: &mut Vec<f64>,
    ) {
        if out.len() != previous.len() {
            return self.propagate_into(previous, noise, out);
        }
        for &c in coords {
            out[c] = previous[c] + noise[c];
        }
    }

    fn log_likelihoods(
        &self,
        obs: &[f64],
        batch: Batch<'_, Vec<f64>, ()>,
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        if obs.len() != self.dim {
            return Err(format!(
                "observation has {} values, the model has dimension {}",
                obs.len(),
                self.dim
            )
            .into());
        }
        let density = match self.mode {
            PartialLikelihood::Dirac => &self.densities[0],
            PartialLikelihood::Exact => {
                match self.masks.get(batch.block) {
                    Some(m) if m.as_slice() == batch.sampled => {}
                    _ => {
                        return Err(
                            "exact random-walk model was built for other blocks than the filter's"
                                .into(),
                        );
                    }
                }
                &self.densities[batch.block]
            }
        };
        if self.parallel {
            out.par_iter_mut()
                .zip(batch.states.par_iter())
                .for_each_init(Vec::new, |scratch, (o, x)| {
                    *o = density.log_pdf_diff(obs, x, scratch)
                });
        } else {
            let mut scratch = Vec::new();
            for (o, x) in out.iter_mut().zip(batch.states) {
                *o = density.log_pdf_diff(obs, x, &mut scratch);
            }
        }
        Ok(())
    }
}
