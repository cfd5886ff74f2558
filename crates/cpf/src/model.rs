//! The model trait: the paper's noise form, with batch scoring.

use crate::BoxError;

/// A state-space model in the paper's noise form.
///
/// A state is propagated from the previous frame's state by a deterministic
/// function of a standard-normal noise vector `v ~ N(0, I_D)`, and the filter
/// asks for the log-likelihood of **all particles at once** after each
/// sampling block (one call per block; a depth tracker turns it into one
/// renderer batch).
///
/// * `State` is what the model propagates and scores (a pose set, a vector).
/// * `Aux` is per-particle auxiliary data that travels with its particle
///   through resampling (moved to its first copy, and cloned with
///   `clone_from`, reusing buffers, only for each further duplicate):
///   occlusion probabilities, cached renders. Use `()` when there is none.
/// * `Observation` is what [`step`](crate::CoordinateParticleFilter::step)
///   is given each frame.
///
/// # Non-finite log-likelihoods
/// A NaN or +∞ written by [`log_likelihoods`](Model::log_likelihoods) counts
/// as −∞ (the particle gets weight zero). What happens when every particle
/// has weight zero is set by [`DegeneratePolicy`](crate::DegeneratePolicy).
pub trait Model: Sync {
    /// The propagated and scored state of one particle.
    type State: Clone + Send + Sync;
    /// Per-particle auxiliary data carried through resampling.
    type Aux: Clone + Send + Sync;
    /// One frame's observation.
    type Observation: ?Sized + Sync;

    /// The noise dimension D (must equal the filter's blocks' dimension).
    fn noise_dim(&self) -> usize;

    /// The state reached from `previous` with the accumulated noise vector
    /// `noise` (length D; coordinates not sampled yet in this frame are 0).
    fn propagate(&self, previous: &Self::State, noise: &[f64]) -> Self::State;

    /// Like [`propagate`](Model::propagate) but writes into an existing state;
    /// override it to avoid allocating (the filter only calls this one).
    fn propagate_into(&self, previous: &Self::State, noise: &[f64], out: &mut Self::State) {
        *out = self.propagate(previous, noise);
    }

    /// Re-propagates `out` after a block sampled the noise coordinates
    /// `coords`. The filter calls it for every block after the first of a
    /// frame, when `out` already is the propagation of `previous` with the
    /// same `noise` except at `coords` (resampling copies state, previous
    /// state and noise together). A model whose state splits into parts that
    /// depend on disjoint noise coordinates can override it to recompute only
    /// the parts `coords` touch; the default recomputes everything.
    fn propagate_block(
        &self,
        previous: &Self::State,
        noise: &[f64],
        coords: &[usize],
        out: &mut Self::State,
    ) {
        let _ = coords;
        self.propagate_into(previous, noise, out);
    }

    /// Writes into `out[i]` the log-likelihood of particle `i` of the batch
    /// (all particles). Called once per block, after the block's noise
    /// coordinates were sampled and every particle re-propagated. The model
    /// may score in parallel internally. [`Batch`] says which block was just
    /// sampled and which coordinates are sampled so far, so a model can
    /// re-score only what the block changed, or integrate out the coordinates
    /// not yet sampled (the exact CPF). The value is the full (partial)
    /// log-likelihood of the particle, not an increment: the filter adds the
    /// difference to the value cached at the previous block.
    fn log_likelihoods(
        &self,
        obs: &Self::Observation,
        batch: Batch<'_, Self::State, Self::Aux>,
        out: &mut [f64],
    ) -> Result<(), BoxError>;

    /// The model's ranking of the block groups for
    /// [`BlockOrder::Model`](crate::BlockOrder::Model): one priority per
    /// group id (see [`Blocks::with_groups`](crate::Blocks::with_groups);
    /// ids index the vector), higher first. Called once per frame, before
    /// the first block, with the particles and weights the frame starts
    /// from. The default (`None`) keeps the fixed order; so does a vector
    /// too short for a group id.
    fn group_priorities(&self, states: &[Self::State], weights: &[f64]) -> Option<Vec<f64>> {
        let _ = (states, weights);
        None
    }

    /// Called once per frame after the last block (and its resampling), so
    /// the model can update each particle's auxiliary data (for example the
    /// occlusion posterior). The default does nothing.
    fn end_frame(
        &self,
        obs: &Self::Observation,
        states: &[Self::State],
        aux: &mut [Self::Aux],
    ) -> Result<(), BoxError> {
        let _ = (obs, states, aux);
        Ok(())
    }
}

/// Everything a model sees when asked to score one block's particles.
pub struct Batch<'a, S, A> {
    /// Frame index (0 for the first call of `step`).
    pub frame: u64,
    /// Position of the block just sampled in this frame's sampling order
    /// (0 = the frame's first block). With the default
    /// [`BlockOrder::Fixed`](crate::BlockOrder::Fixed) this is also the
    /// block's index in the filter's [`Blocks`](crate::Blocks); with another
    /// order use [`Batch::coords`] and [`Batch::sampled`].
    pub block: usize,
    /// Number of blocks per frame.
    pub num_blocks: usize,
    /// The noise coordinates sampled in this block.
    pub coords: &'a [usize],
    /// `sampled[j]`: noise coordinate j has been sampled in this frame
    /// (by the blocks at positions `0..=block`); the others are 0 in the
    /// accumulated noise.
    pub sampled: &'a [bool],
    /// The particles' current states (propagated with the accumulated noise).
    pub states: &'a [S],
    /// The particles' states at the end of the previous frame.
    pub previous: &'a [S],
    /// Accumulated noise, row-major `N × D` (see [`Batch::noise_of`]).
    pub noise: &'a [f64],
    /// The particles' auxiliary data; the model may update caches in it.
    pub aux: &'a mut [A],
}

impl<S, A> Batch<'_, S, A> {
    /// Number of particles in the batch.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether the batch has no particles (never, for a valid filter).
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The noise dimension D.
    pub fn dim(&self) -> usize {
        self.sampled.len()
    }

    /// The accumulated noise vector of particle `i`.
    pub fn noise_of(&self, i: usize) -> &[f64] {
        let d = self.dim();
        &self.noise[i * d..(i + 1) * d]
    }

    /// Whether this is the frame's last block.
    pub fn is_last(&self) -> bool {
        self.block + 1 == self.num_blocks
    }
}
