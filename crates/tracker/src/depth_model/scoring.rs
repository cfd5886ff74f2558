//! The model's scoring paths behind one private trait, [`ScoringPath`]:
//! [`Incremental`] (re-render and re-score only what a block moved, the
//! default), [`Full`] (every footprint at every evaluation, the reference)
//! and [`Batched`] (every particle's whole image from a batch renderer,
//! scored as [`Full`] scores). The model holds one, chosen when it is built
//! from its [`Scoring`](super::Scoring).

use cpf::BoxError;

use super::{DepthModel, ParticleCache};
use crate::batch::BatchRender;
use crate::kinematics::Kinematics;
use crate::likelihood::FrameTerms;
use crate::tiles::OccChain;

/// How a model scores its particles (see the module docs).
pub(super) trait ScoringPath<K: Kinematics>: Send + Sync {
    /// What renders the likelihood's depth images.
    fn info(&self) -> String {
        "cpu rasteriser".into()
    }

    /// Whether particles keep per-pixel terms between evaluations.
    fn incremental(&self) -> bool {
        false
    }

    /// One particle's log-likelihood of `state` against `obs`, rendered on
    /// the CPU; `fresh`: the cache holds nothing of this frame's terms
    /// (the first block, or a stale cache).
    fn score_one(
        &self,
        m: &DepthModel<K>,
        cache: &mut ParticleCache,
        state: &K::State,
        obs: &FrameTerms,
        chain: &OccChain,
        fresh: bool,
    ) -> f64;

    /// Every particle of a block, into `out`: [`ScoringPath::score_one`] on
    /// the model's threads, plus the model's finer views.
    fn score_batch(
        &self,
        m: &DepthModel<K>,
        obs: &FrameTerms,
        states: &[K::State],
        aux: &mut [ParticleCache],
        out: &mut [f64],
        first: bool,
    ) -> Result<(), BoxError> {
        let chain = &m.chain;
        let epoch = chain.epoch();
        m.for_each_particle(aux, out, |i, cache| {
            let fresh = first || !cache.scored || cache.scored_epoch != epoch;
            self.score_one(m, cache, &states[i], obs, chain, fresh)
                + m.score_views(cache, &states[i])
        });
        Ok(())
    }

    /// The occlusion posterior of every particle's final state.
    fn end_frame(
        &self,
        m: &DepthModel<K>,
        obs: &FrameTerms,
        states: &[K::State],
        aux: &mut [ParticleCache],
        scratch: &mut [f64],
    ) -> Result<(), BoxError> {
        m.for_each_particle(aux, scratch, |i, cache| {
            m.posterior(cache, &states[i], obs, None)
        });
        Ok(())
    }
}

/// Re-render and re-score only what a block moved.
pub(super) struct Incremental;

/// Re-render and re-score every footprint at every evaluation.
pub(super) struct Full;

/// Every particle's whole image rendered in one batch per block.
pub(super) struct Batched(pub(super) BatchRender);

impl<K: Kinematics> ScoringPath<K> for Incremental {
    fn incremental(&self) -> bool {
        true
    }

    fn score_one(
        &self,
        m: &DepthModel<K>,
        cache: &mut ParticleCache,
        state: &K::State,
        obs: &FrameTerms,
        chain: &OccChain,
        fresh: bool,
    ) -> f64 {
        if fresh {
            m.score_first(cache, state, obs, chain)
        } else {
            m.score_incremental(cache, state, obs, chain)
        }
    }
}

impl<K: Kinematics> ScoringPath<K> for Full {
    fn score_one(
        &self,
        m: &DepthModel<K>,
        cache: &mut ParticleCache,
        state: &K::State,
        obs: &FrameTerms,
        chain: &OccChain,
        _fresh: bool,
    ) -> f64 {
        m.score_full(cache, state, obs, chain, None)
    }
}

impl<K: Kinematics> ScoringPath<K> for Batched {
    fn info(&self) -> String {
        self.0.info().to_string()
    }

    /// On the CPU, as [`Full`] scores (a view's images are not batched).
    fn score_one(
        &self,
        m: &DepthModel<K>,
        cache: &mut ParticleCache,
        state: &K::State,
        obs: &FrameTerms,
        chain: &OccChain,
        _fresh: bool,
    ) -> f64 {
        m.score_full(cache, state, obs, chain, None)
    }

    fn score_batch(
        &self,
        m: &DepthModel<K>,
        obs: &FrameTerms,
        states: &[K::State],
        aux: &mut [ParticleCache],
        out: &mut [f64],
        _first: bool,
    ) -> Result<(), BoxError> {
        let chain = &m.chain;
        let px = m.width * m.height;
        self.0.render_chunks(states, |range, tiles| {
            let (caches, out) = (&mut aux[range.clone()], &mut out[range.clone()]);
            let states = &states[range];
            m.for_each_particle(caches, out, |j, cache| {
                let depth = &tiles[j * px..(j + 1) * px];
                m.score_full(cache, &states[j], obs, chain, Some(depth))
                    + m.score_views(cache, &states[j])
            });
        })
    }

    fn end_frame(
        &self,
        m: &DepthModel<K>,
        obs: &FrameTerms,
        states: &[K::State],
        aux: &mut [ParticleCache],
        scratch: &mut [f64],
    ) -> Result<(), BoxError> {
        let px = m.width * m.height;
        self.0.render_chunks(states, |range, tiles| {
            let (caches, out) = (&mut aux[range.clone()], &mut scratch[range.clone()]);
            let states = &states[range];
            m.for_each_particle(caches, out, |j, cache| {
                m.posterior(cache, &states[j], obs, Some(&tiles[j * px..(j + 1) * px]))
            });
        })
    }
}
