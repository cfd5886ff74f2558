//! The coordinate particle filter (and, with a single block, the bootstrap
//! particle filter), following the per-frame algorithm the authors ran:
//!
//! 1. remember each particle's state as `previous`; zero its accumulated
//!    noise and its cached log-likelihood;
//! 2. for each block b, in the frame's order ([`crate::order`]): draw
//!    N(0,1) for the block's noise coordinates only (coordinate c of slot i
//!    from a stream keyed by (seed, frame, i, c))
//!    (later coordinates stay 0: the Dirac approximation, unless the model
//!    integrates them out); re-propagate from `previous`; score all particles
//!    in one batch call; add `L_b − L_cached` to each log-weight and cache
//!    `L_b`; resample if the criterion says so (a resampled particle takes its
//!    parent's state, previous state, accumulated noise, cached
//!    log-likelihood and aux; weights become uniform);
//! 3. call the model's end-of-frame hook.
//!
//! Weights carry over between frames when no resampling happens.

use rayon::prelude::*;

use crate::FilterError;
use crate::blocks::Blocks;
use crate::estimate;
use crate::model::{Batch, Model};
use crate::order::{BlockOrder, OrderState};
use crate::resample::{Criterion, Scheme};
use crate::rng::{frame_key, noise_normal, particle_key, resampling_stream};
use crate::weights;

/// Below this many particles a filter runs serially even when
/// [`FilterConfig::parallel`] is set: rayon's per-call overhead (a few µs)
/// would exceed the work (measured in `benches/filters.rs`).
pub const PARALLEL_MIN_PARTICLES: usize = 512;

/// Particles per rayon task.
const PARALLEL_CHUNK: usize = 128;

/// What to do when every particle ends up with weight zero after a block
/// (every log-likelihood −∞ or NaN, or finite only on zero-weight particles).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DegeneratePolicy {
    /// Return [`FilterError::AllWeightsZero`]. The weights are left uniform
    /// (never NaN) and the states as propagated so far in that frame: the
    /// caller should re-initialise the filter with
    /// [`CoordinateParticleFilter::reset`].
    #[default]
    Error,
    /// Reset the weights to uniform and carry on: particles whose
    /// log-likelihood was not finite get a cached log-likelihood of 0 (as at
    /// the start of a frame). The block is flagged in the [`StepReport`] and
    /// adds nothing to the log-evidence.
    ResetUniform,
}

/// How a filter runs: blocks, resampling, seed.
#[derive(Debug, Clone)]
pub struct FilterConfig {
    /// The sampling blocks (a single block = the bootstrap PF).
    pub blocks: Blocks,
    /// Resampling scheme (default multinomial, as the authors).
    pub scheme: Scheme,
    /// When to resample after a block (default KL > 2.0, as the authors).
    pub criterion: Criterion,
    /// Seed of every random draw.
    pub seed: u64,
    /// Behaviour when all weights are zero.
    pub degenerate: DegeneratePolicy,
    /// In which order the blocks are sampled each frame (default: their
    /// own order, as the paper).
    pub order: BlockOrder,
    /// Propagate and copy particles in parallel with rayon. Results are
    /// bit-identical either way; switch it off when the caller already runs
    /// many small filters in parallel.
    pub parallel: bool,
}

impl FilterConfig {
    /// A configuration with the authors' defaults (multinomial, KL > 2.0),
    /// seed 0, [`DegeneratePolicy::Error`], parallel.
    pub fn new(blocks: Blocks) -> Self {
        Self {
            blocks,
            scheme: Scheme::default(),
            criterion: Criterion::default(),
            seed: 0,
            degenerate: DegeneratePolicy::default(),
            order: BlockOrder::default(),
            parallel: true,
        }
    }

    /// The bootstrap particle filter over a `dim`-dimensional noise.
    pub fn bootstrap(dim: usize) -> Result<Self, FilterError> {
        Ok(Self::new(Blocks::single(dim)?))
    }

    /// The paper's CPF: one block per noise coordinate.
    pub fn per_coordinate(dim: usize) -> Result<Self, FilterError> {
        Ok(Self::new(Blocks::per_coordinate(dim)?))
    }

    /// Sets the seed.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Sets the resampling scheme and criterion.
    pub fn with_resampling(mut self, scheme: Scheme, criterion: Criterion) -> Self {
        self.scheme = scheme;
        self.criterion = criterion;
        self
    }

    /// Sets the degenerate-weights policy.
    pub fn with_degenerate(mut self, policy: DegeneratePolicy) -> Self {
        self.degenerate = policy;
        self
    }

    /// Sets the block order.
    pub fn with_order(mut self, order: BlockOrder) -> Self {
        self.order = order;
        self
    }

    /// Switches rayon parallelism on or off.
    pub fn with_parallel(mut self, parallel: bool) -> Self {
        self.parallel = parallel;
        self
    }
}

/// Diagnostics of one block of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockReport {
    /// Which block (its index in the filter's [`Blocks`]) was sampled.
    pub id: usize,
    /// Effective sample size after the weight update (before resampling).
    pub ess: f64,
    /// KL(w ‖ uniform) after the weight update (before resampling).
    pub kl: f64,
    /// Whether the particles were resampled after this block.
    pub resampled: bool,
    /// `log Σ w_i exp(L_b,i − L_cached,i)`: this block's log-evidence factor.
    pub log_evidence: f64,
    /// Whether all weights were zero and reset ([`DegeneratePolicy::ResetUniform`]).
    pub degenerate: bool,
}

/// Diagnostics of one call of [`CoordinateParticleFilter::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// The frame index that was processed.
    pub frame: u64,
    /// One entry per block, in sampling order (see [`BlockReport::id`]).
    pub blocks: Vec<BlockReport>,
}

impl StepReport {
    /// This frame's log-evidence estimate `log p̂(y_t | y_1:t−1)`.
    pub fn log_evidence(&self) -> f64 {
        self.blocks.iter().map(|b| b.log_evidence).sum()
    }

    /// How many blocks resampled.
    pub fn resample_count(&self) -> usize {
        self.blocks.iter().filter(|b| b.resampled).count()
    }

    /// How many blocks had all weights zero (and were reset).
    pub fn degenerate_count(&self) -> usize {
        self.blocks.iter().filter(|b| b.degenerate).count()
    }

    /// ESS after the last block's weight update.
    pub fn final_ess(&self) -> f64 {
        self.blocks.last().map_or(0.0, |b| b.ess)
    }
}

/// A coordinate particle filter over states `S` with per-particle aux `A`.
/// With [`Blocks::single`] it is the bootstrap particle filter.
///
/// ```
/// use cpf::{CoordinateParticleFilter, FilterConfig, PartialLikelihood, RandomWalkModel, Blocks};
/// let blocks = Blocks::per_coordinate(2).unwrap();
/// let model = RandomWalkModel::equicorrelated(2, 0.3, PartialLikelihood::Exact, &blocks).unwrap();
/// let mut f = CoordinateParticleFilter::from_states(
///     FilterConfig::new(blocks).with_seed(1), vec![vec![0.0; 2]; 100]).unwrap();
/// f.step(&model, &[0.5, -0.2][..]).unwrap();
/// let mean = f.mean();
/// assert_eq!(mean.len(), 2);
/// ```
#[derive(Debug, Clone)]
pub struct CoordinateParticleFilter<S, A = ()> {
    config: FilterConfig,
    states: Vec<S>,
    previous: Vec<S>,
    aux: Vec<A>,
    noise: Vec<f64>,
    cached: Vec<f64>,
    log_w: Vec<f64>,
    w: Vec<f64>,
    frame: u64,
    log_evidence: f64,
    // Scratch buffers reused across frames.
    ll: Vec<f64>,
    ancestors: Vec<usize>,
    /// How a resampling rearranges the particles in place (scratch of
    /// `apply_ancestors`).
    plan: ResamplePlan,
    noise_tmp: Vec<f64>,
    cached_tmp: Vec<f64>,
    /// This frame's block order (and what `Auto` learned).
    order: OrderState,
    /// Which noise coordinates this frame has sampled so far.
    sampled: Vec<bool>,
}

/// The bootstrap particle filter is the CPF with a single block.
pub type ParticleFilter<S, A = ()> = CoordinateParticleFilter<S, A>;

impl<S: Clone + Send + Sync, A: Clone + Send + Sync> CoordinateParticleFilter<S, A> {
    /// A filter whose particles start at `states` with aux `aux` (same
    /// length, at least one), uniform weights, frame 0.
    pub fn new(config: FilterConfig, states: Vec<S>, aux: Vec<A>) -> Result<Self, FilterError> {
        config.criterion.validate()?;
        let n = states.len();
        if n == 0 {
            return Err(FilterError::NoParticles);
        }
        if aux.len() != n {
            return Err(FilterError::DimensionMismatch(format!(
                "{n} states but {} aux entries",
                aux.len()
            )));
        }
        let d = config.blocks.dim();
        let lw = -(n as f64).ln();
        Ok(Self {
            previous: states.clone(),
            states,
            aux,
            noise: vec![0.0; n * d],
            noise_tmp: vec![0.0; n * d],
            cached: vec![0.0; n],
            cached_tmp: vec![0.0; n],
            log_w: vec![lw; n],
            w: vec![1.0 / n as f64; n],
            frame: 0,
            log_evidence: 0.0,
            ll: vec![0.0; n],
            ancestors: vec![0; n],
            plan: ResamplePlan::default(),
            order: OrderState::default(),
            sampled: vec![false; d],
            config,
        })
    }

    /// Re-initialises particles (any count), weights, frame counter and
    /// log-evidence, keeping the configuration.
    pub fn reset(&mut self, states: Vec<S>, aux: Vec<A>) -> Result<(), FilterError> {
        *self = Self::new(self.config.clone(), states, aux)?;
        Ok(())
    }

    /// Runs one frame: every block in order, then the model's end-of-frame
    /// hook. See the module docs for the algorithm.
    pub fn step<M>(&mut self, model: &M, obs: &M::Observation) -> Result<StepReport, FilterError>
    where
        M: Model<State = S, Aux = A>,
    {
        let d = self.config.blocks.dim();
        if model.noise_dim() != d {
            return Err(FilterError::DimensionMismatch(format!(
                "model noise dimension {} but blocks cover {d}",
                model.noise_dim()
            )));
        }
        let n = self.states.len();
        let parallel = self.config.parallel && n >= PARALLEL_MIN_PARTICLES;
        // 1. Start of frame: the current states become `previous` (a swap:
        //    every block re-propagates all of `states` from `previous`).
        std::mem::swap(&mut self.states, &mut self.previous);
        self.noise.fill(0.0);
        self.cached.fill(0.0);

        let mut report = StepReport {
            frame: self.frame,
            blocks: Vec::with_capacity(self.config.blocks.len()),
        };
        let seed = self.config.seed;
        let frame = self.frame;
        let fkey = frame_key(seed, frame);
        let num_blocks = self.config.blocks.len();
        let priorities = match self.config.order {
            BlockOrder::Model => model.group_priorities(&self.previous, &self.w),
            _ => None,
        };
        self.order.plan(
            self.config.order,
            &self.config.blocks,
            seed,
            frame,
            priorities.as_deref(),
        );
        self.sampled.fill(false);
        // ESS of the weights before the next block's update (they carry
        // over from the last frame unless it ended with a resampling).
        let mut ess_before = weights::ess(&self.w);
        for b in 0..num_blocks {
            let id = self.order.order[b];
            let coords = self.config.blocks.block(id);
            for &c in coords {
                self.sampled[c] = true;
            }
            // 2a–b. Sample this block's coordinates, re-propagate.
            {
                let previous = &self.previous;
                let work = |i: usize, (state, row): (&mut S, &mut [f64])| {
                    let pkey = particle_key(fkey, i as u64);
                    for &c in coords {
                        row[c] = noise_normal(pkey, c as u64);
                    }
                    if b == 0 {
                        model.propagate_into(&previous[i], row, state);
                    } else {
                        model.propagate_block(&previous[i], row, coords, state);
                    }
                };
                if parallel {
                    self.states
                        .par_iter_mut()
                        .zip(self.noise.par_chunks_mut(d))
                        .enumerate()
                        .with_min_len(PARALLEL_CHUNK)
                        .for_each(|(i, x)| work(i, x));
                } else {
                    self.states
                        .iter_mut()
                        .zip(self.noise.chunks_mut(d))
                        .enumerate()
                        .for_each(|(i, x)| work(i, x));
                }
            }
            // 2c. Score all particles in one call.
            self.ll.fill(f64::NEG_INFINITY);
            let batch = Batch {
                frame,
                block: b,
                num_blocks,
                coords,
                sampled: &self.sampled,
                states: &self.states,
                previous: &self.previous,
                noise: &self.noise,
                aux: &mut self.aux,
            };
            model
                .log_likelihoods(obs, batch, &mut self.ll)
                .map_err(FilterError::Model)?;
            // Weight update in log space; non-finite scores count as −∞.
            for i in 0..n {
                let l = self.ll[i];
                let l = if l.is_nan() || l == f64::INFINITY {
                    f64::NEG_INFINITY
                } else {
                    l
                };
                let c = self.cached[i];
                let inc = if l == f64::NEG_INFINITY {
                    f64::NEG_INFINITY
                } else if c == f64::NEG_INFINITY {
                    l
                } else {
                    l - c
                };
                self.ll[i] = l;
                self.log_w[i] += inc;
                self.cached[i] = l;
            }
            // Normalise (one exp per particle), with ESS and KL in the same pass.
            let uniform = -(n as f64).ln();
            let mut block_report = BlockReport {
                id,
                ess: 0.0,
                kl: 0.0,
                resampled: false,
                log_evidence: 0.0,
                degenerate: false,
            };
            let Some(norm) = weights::normalize(&mut self.log_w, &mut self.w) else {
                // Every weight zero: the weights are left uniform.
                match self.config.degenerate {
                    DegeneratePolicy::Error => {
                        self.frame += 1;
                        return Err(FilterError::AllWeightsZero { frame, block: b });
                    }
                    DegeneratePolicy::ResetUniform => {
                        for c in &mut self.cached {
                            if !c.is_finite() {
                                *c = 0.0;
                            }
                        }
                        block_report.degenerate = true;
                        block_report.ess = n as f64;
                        ess_before = n as f64;
                        report.blocks.push(block_report);
                        continue;
                    }
                }
            };
            self.log_evidence += norm.log_sum;
            block_report.log_evidence = norm.log_sum;
            block_report.ess = norm.ess;
            block_report.kl = norm.kl;
            self.order.observe(id, ess_before, block_report.ess);
            ess_before = block_report.ess;
            // 2d. Resample if the weights are too uneven.
            if self
                .config
                .criterion
                .should_resample(n, block_report.ess, block_report.kl)
            {
                let mut rng = resampling_stream(seed, frame, b as u64);
                self.config
                    .scheme
                    .resample(&self.w, &mut rng, &mut self.ancestors);
                self.apply_ancestors(b + 1 == num_blocks);
                self.log_w.fill(uniform);
                self.w.fill(1.0 / n as f64);
                block_report.resampled = true;
                ess_before = n as f64;
            }
            report.blocks.push(block_report);
        }
        // 3. End of frame.
        model
            .end_frame(obs, &self.states, &mut self.aux)
            .map_err(FilterError::Model)?;
        self.frame += 1;
        Ok(report)
    }

    /// Makes every particle a copy of its parent (`self.ancestors`) in
    /// place: each duplicate a resampling made is cloned (`clone_from`)
    /// into the buffer of a particle that left no child, and then every
    /// value is moved to its new index by swaps. So a model whose aux is a
    /// large per-particle cache pays one copy per duplicate and nothing for
    /// the particles it kept, and no stale copy survives to share (and
    /// force copies of) its buffers. After the last block `previous` is
    /// dead (the next frame replaces it), so it is not rearranged.
    fn apply_ancestors(&mut self, last_block: bool) {
        let d = self.config.blocks.dim();
        let a = &self.ancestors;
        self.plan.prepare(a);
        self.plan.apply(&mut self.states, a);
        if !last_block {
            self.plan.apply(&mut self.previous, a);
        }
        self.plan.apply(&mut self.aux, a);
        for (i, row) in self.noise_tmp.chunks_mut(d).enumerate() {
            row.copy_from_slice(&self.noise[a[i] * d..(a[i] + 1) * d]);
        }
        for (i, c) in self.cached_tmp.iter_mut().enumerate() {
            *c = self.cached[a[i]];
        }
        std::mem::swap(&mut self.noise, &mut self.noise_tmp);
        std::mem::swap(&mut self.cached, &mut self.cached_tmp);
    }

    /// The particles' states.
    pub fn states(&self) -> &[S] {
        &self.states
    }

    /// Mutable access to the states (e.g. to re-centre a reference pose).
    /// Takes effect as the `previous` states of the next frame.
    pub fn states_mut(&mut self) -> &mut [S] {
        &mut self.states
    }

    /// The particles' auxiliary data.
    pub fn aux(&self) -> &[A] {
        &self.aux
    }

    /// Mutable access to the particles' auxiliary data.
    pub fn aux_mut(&mut self) -> &mut [A] {
        &mut self.aux
    }

    /// Multiplies every particle's weight by `exp(delta[i])` and
    /// renormalises: the importance correction of a proposal other than the
    /// model's (e.g. particles redrawn from a mixture between frames: add
    /// `ln p(x) − ln q(x)`). Non-finite `delta` entries give the particle
    /// weight 0; if every weight would be 0 they are reset to uniform.
    ///
    /// # Errors
    /// If `delta` does not have one entry per particle.
    pub fn reweight(&mut self, delta: &[f64]) -> Result<(), FilterError> {
        if delta.len() != self.log_w.len() {
            return Err(FilterError::DimensionMismatch(format!(
                "{} weight corrections for {} particles",
                delta.len(),
                self.log_w.len()
            )));
        }
        for (lw, d) in self.log_w.iter_mut().zip(delta) {
            *lw = if d.is_finite() {
                *lw + d
            } else {
                f64::NEG_INFINITY
            };
        }
        crate::weights::normalize(&mut self.log_w, &mut self.w);
        Ok(())
    }

    /// Normalised weights (sum 1).
    pub fn weights(&self) -> &[f64] {
        &self.w
    }

    /// Normalised log-weights (log-sum-exp 0).
    pub fn log_weights(&self) -> &[f64] {
        &self.log_w
    }

    /// The last frame's accumulated noise, row-major `N × D`.
    pub fn noise(&self) -> &[f64] {
        &self.noise
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether there are no particles (never, for a constructed filter).
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Number of frames stepped so far.
    pub fn frame(&self) -> u64 {
        self.frame
    }

    /// Effective sample size of the current weights.
    pub fn ess(&self) -> f64 {
        weights::ess(&self.w)
    }

    /// KL(w ‖ uniform) of the current weights.
    pub fn kl(&self) -> f64 {
        weights::kl_to_uniform(&self.w)
    }

    /// Running log marginal-likelihood estimate `log p̂(y_1:t)`.
    pub fn log_evidence(&self) -> f64 {
        self.log_evidence
    }

    /// The configuration.
    pub fn config(&self) -> &FilterConfig {
        &self.config
    }
}

impl<S: Clone + Send + Sync, A: Clone + Send + Sync + Default> CoordinateParticleFilter<S, A> {
    /// A filter with `A::default()` aux for every particle.
    pub fn from_states(config: FilterConfig, states: Vec<S>) -> Result<Self, FilterError> {
        let aux = vec![A::default(); states.len()];
        Self::new(config, states, aux)
    }
}

impl<S: Clone + Send + Sync + AsRef<[f64]>, A: Clone + Send + Sync> CoordinateParticleFilter<S, A> {
    /// Importance-weighted mean of vector states.
    pub fn mean(&self) -> nalgebra::DVector<f64> {
        estimate::weighted_mean(&self.states, &self.w)
    }

    /// Importance-weighted covariance of vector states.
    pub fn covariance(&self) -> nalgebra::DMatrix<f64> {
        estimate::weighted_covariance(&self.states, &self.w)
    }
}

/// How to turn `items` into `items[ancestors[i]]` for every `i` in place.
///
/// A parent's first child takes the parent's own value; each further child
/// (a duplicate) takes the buffer of a particle that left no child (there
/// are exactly as many), in index order, and a copy of its parent. After
/// those copies every value sits at `src[i]`, a permutation, which is
/// applied as a list of swaps (its cycles).
#[derive(Debug, Clone, Default)]
struct ResamplePlan {
    /// `(buffer, parent)` of each duplicate.
    copies: Vec<(usize, usize)>,
    /// The swaps that move every value to its new index.
    swaps: Vec<(usize, usize)>,
    /// Scratch: where particle `i`'s new value is before the swaps.
    src: Vec<usize>,
    /// Scratch: per particle, whether it has a child / has been placed.
    flag: Vec<bool>,
    /// Scratch: the particles that left no child.
    childless: Vec<usize>,
}

impl ResamplePlan {
    /// Plans the rearrangement for `ancestors` (each `< ancestors.len()`).
    fn prepare(&mut self, ancestors: &[usize]) {
        let n = ancestors.len();
        let (copies, swaps, src, flag, childless) = (
            &mut self.copies,
            &mut self.swaps,
            &mut self.src,
            &mut self.flag,
            &mut self.childless,
        );
        copies.clear();
        swaps.clear();
        flag.clear();
        flag.resize(n, false);
        for &p in ancestors {
            flag[p] = true;
        }
        childless.clear();
        childless.extend((0..n).filter(|&p| !flag[p]));
        // flag[p] now: parent p's first child is still to come. There are
        // exactly as many duplicates as childless particles.
        src.clear();
        let mut next = 0;
        for &p in ancestors {
            if flag[p] {
                flag[p] = false;
                src.push(p);
            } else {
                let b = childless[next];
                next += 1;
                copies.push((b, p));
                src.push(b);
            }
        }
        // Cycles of `src`: new[j] = old[src[j]].
        flag.fill(false);
        for i in 0..n {
            if flag[i] {
                continue;
            }
            flag[i] = true;
            let mut j = i;
            while src[j] != i {
                let k = src[j];
                swaps.push((j, k));
                flag[k] = true;
                j = k;
            }
        }
    }

    /// Rearranges `items` as planned (for the `ancestors` it was planned
    /// with).
    fn apply<T: Clone>(&self, items: &mut [T], ancestors: &[usize]) {
        debug_assert_eq!(items.len(), ancestors.len());
        for &(b, p) in &self.copies {
            // b is childless and p a parent, so they differ.
            let (dst, src) = if b < p {
                let (lo, hi) = items.split_at_mut(p);
                (&mut lo[b], &hi[0])
            } else {
                let (lo, hi) = items.split_at_mut(b);
                (&mut hi[0], &lo[p])
            };
            dst.clone_from(src);
        }
        for &(j, k) in &self.swaps {
            items.swap(j, k);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::ResamplePlan;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_plan_gives_every_particle_its_parent_in_place() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut plan = ResamplePlan::default();
        for n in [1usize, 2, 3, 7, 27, 100] {
            for round in 0..50 {
                // Every kind of ancestry: all from one parent, the identity,
                // a permutation-free shuffle, and random draws.
                let a: Vec<usize> = match round {
                    0 => vec![n / 2; n],
                    1 => (0..n).collect(),
                    2 => (0..n).rev().collect(),
                    _ => (0..n).map(|_| rng.random_range(0..n)).collect(),
                };
                let old: Vec<(usize, u32)> = (0..n).map(|i| (i, 7)).collect();
                let mut items = old.clone();
                plan.prepare(&a);
                plan.apply(&mut items, &a);
                let want: Vec<(usize, u32)> = a.iter().map(|&p| old[p]).collect();
                assert_eq!(items, want, "n {n} ancestors {a:?}");
                let mut parents = a.clone();
                parents.sort_unstable();
                parents.dedup();
                assert_eq!(plan.copies.len(), n - parents.len());
            }
        }
    }
}
