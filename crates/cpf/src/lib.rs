//! `cpf`: the Coordinate Particle Filter (Wüthrich, Bohg, Kappler, Pfreundt,
//! Schaal, ICRA 2015), the bootstrap particle filter, resampling, and a Kalman
//! filter as the linear-Gaussian reference. It knows nothing of images.
//!
//! # How to start
//! 1. Implement [`Model`] for your system in the paper's noise form: a state
//!    type, the noise dimension D, `propagate(previous, noise)` with
//!    `noise ~ N(0, I_D)`, and [`Model::log_likelihoods`], which scores **all
//!    particles of one block in one call** (see [`Batch`] for what it is told).
//!    Per-particle data that must follow a particle through resampling goes in
//!    `Model::Aux`; [`Model::end_frame`] updates it after each frame.
//! 2. Choose sampling [`Blocks`] — [`Blocks::per_coordinate`] (the paper),
//!    [`Blocks::grouped`] (6 per rigid object), [`Blocks::single`] (the PF) —
//!    and a particle count, e.g. by [`equal_budget`].
//! 3. Build a [`CoordinateParticleFilter`] from a [`FilterConfig`] and
//!    initial states, then call [`step`](CoordinateParticleFilter::step)
//!    with each observation and read [`states`](CoordinateParticleFilter::states)
//!    and [`weights`](CoordinateParticleFilter::weights).
//!
//! ```
//! use cpf::*;
//! let d = 3;
//! let blocks = Blocks::per_coordinate(d).unwrap();
//! let n = equal_budget(300, &blocks).unwrap(); // 100 particles
//! let model = RandomWalkModel::equicorrelated(d, 0.2, PartialLikelihood::Dirac, &blocks).unwrap();
//! let mut filter = CoordinateParticleFilter::from_states(
//!     FilterConfig::new(blocks).with_seed(42), vec![vec![0.0; d]; n]).unwrap();
//! let report = filter.step(&model, &[0.1, 0.2, -0.3][..]).unwrap();
//! assert_eq!(report.blocks.len(), 3);
//! println!("mean {:?}, ESS {}", filter.mean(), filter.ess());
//! ```
//!
//! # Determinism
//! Every draw comes from a stream keyed by the seed, the frame, and the
//! particle and noise coordinate (process noise) or the block (resampling);
//! see [`rng`]. Sums over particles run sequentially. A seed
//! fixes the output bit for bit whatever the rayon thread count.
//!
//! # Non-finite log-likelihoods
//! NaN and +∞ scores count as −∞ (weight zero). If every weight is zero after
//! a block, [`DegeneratePolicy`] decides: a typed error
//! ([`FilterError::AllWeightsZero`], the default) or a reset to uniform
//! weights flagged in the [`StepReport`]. NaN never reaches the weights.

#![forbid(unsafe_code)]

pub mod blocks;
pub mod error;
pub mod estimate;
pub mod filter;
pub mod gaussian;
pub mod kalman;
pub mod model;
pub mod order;
pub mod random_walk;
pub mod resample;
pub mod rng;
pub mod weights;

pub use blocks::{Blocks, equal_budget};
pub use error::{BoxError, FilterError};
pub use estimate::{weighted_covariance, weighted_mean};
pub use filter::{
    BlockReport, CoordinateParticleFilter, DegeneratePolicy, FilterConfig, ParticleFilter,
    StepReport,
};
pub use gaussian::GaussianDensity;
pub use kalman::KalmanFilter;
pub use model::{Batch, Model};
pub use order::BlockOrder;
pub use random_walk::{PartialLikelihood, RandomWalkModel};
pub use resample::{Criterion, Scheme};
