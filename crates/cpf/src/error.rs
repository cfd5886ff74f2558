//! The crate's error type.

/// A boxed error returned by a [`Model`](crate::Model) callback (for example a
/// failed GPU render); the filter wraps it in [`FilterError::Model`].
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Everything that can go wrong when building or stepping a filter.
#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    /// The sampling blocks are not a partition of `0..dim`.
    #[error("invalid blocks: {0}")]
    InvalidBlocks(String),
    /// An evaluation budget too small for the number of blocks.
    #[error("evaluation budget {evaluations} is smaller than the number of blocks {blocks}")]
    BudgetTooSmall {
        /// Evaluations per frame that were asked for.
        evaluations: usize,
        /// Number of sampling blocks (each needs one evaluation per particle).
        blocks: usize,
    },
    /// A filter was asked to run with no particles.
    #[error("a filter needs at least one particle")]
    NoParticles,
    /// Sizes that must agree do not (particles vs aux, model vs blocks, …).
    #[error("dimension mismatch: {0}")]
    DimensionMismatch(String),
    /// A parameter outside its domain (resampling ratio, threshold, …).
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// A covariance matrix that is not symmetric positive definite.
    #[error("covariance is not positive definite: {0}")]
    NotPositiveDefinite(String),
    /// Every particle got weight zero (all log-likelihoods −∞ or NaN) while
    /// [`DegeneratePolicy::Error`](crate::DegeneratePolicy::Error) is in force.
    #[error(
        "all particle weights are zero at frame {frame}, block {block} (every log-likelihood was -inf or NaN)"
    )]
    AllWeightsZero {
        /// Frame index (0 for the first call of `step`).
        frame: u64,
        /// Block index within the frame.
        block: usize,
    },
    /// The model's batch scoring or end-of-frame hook failed.
    #[error("model callback failed: {0}")]
    Model(#[source] BoxError),
}
