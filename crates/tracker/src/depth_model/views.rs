//! Finer views: parts of the image (a robot hand's region, say) that a
//! [`DepthModel`] scores at a finer resolution besides the whole image at
//! the tracking resolution.
//!
//! A view is a pinhole camera of its own (the full camera cropped and
//! downsampled less), the observed depth in it, and a weight. A particle's
//! log-likelihood is the whole image's plus, for every view, the weight
//! times the view's log-likelihood of the same state (every box drawn, so
//! that what hides a small link in the image hides it in the view too).
//! Views are placed anew every frame ([`DepthModel::set_views`], before
//! the frame's first block), so every block of a frame scores the same
//! pixels and the CPF's weight ratios stay exact; a view is scored
//! incrementally when the model is (only what a block moved is re-drawn).
//!
//! A view's pixels move with its region, so its per-pixel occlusion
//! probabilities start every frame from the particle's whole-image ones:
//! each view pixel takes the previous frame's posterior of the
//! whole-image pixel it lies in ([`ViewSpec::parent`]), predicted over the
//! interval; the occlusion memory stays the whole image's (the views'
//! posteriors are not kept).

use std::sync::Arc;

use depth_render::Camera;
use depth_render::raster::Rasterizer;

use super::scoring::{Full, Incremental, ScoringPath};
use super::{DepthModel, ModelError, ParticleCache};
use crate::kinematics::Kinematics;
use crate::likelihood::FrameTerms;
use crate::tiles::{OccChain, OccImage};

/// One finer view for a frame (see the module docs).
#[derive(Debug, Clone)]
pub struct ViewSpec {
    /// The view's camera (the full camera cropped and downsampled).
    pub camera: Camera,
    /// The observed depth in it (metres, row-major, the camera's size).
    pub depth: Vec<f32>,
    /// The factor of its log-likelihood (finite, > 0).
    pub weight: f64,
    /// Per view pixel (row-major), the whole image's pixel it lies in
    /// (row-major index at the tracking resolution).
    pub parent: Vec<u32>,
}

/// A view as the model scores it: a model of the view's camera (sharing
/// the parent's shapes, settings and threads), its observation, its weight
/// and the cache a particle starts the frame with.
pub(super) struct View<K: Kinematics> {
    model: DepthModel<K>,
    terms: FrameTerms,
    weight: f64,
    parent: Vec<u32>,
    template: ParticleCache,
}

impl<K: Kinematics + Clone> DepthModel<K> {
    /// Sets the finer views of the next frame (none: `specs` empty). Call
    /// it before the frame's first block; every particle's view caches
    /// start over.
    pub fn set_views(&mut self, specs: Vec<ViewSpec>) -> Result<(), ModelError> {
        self.views_frame += 1;
        self.views.clear();
        for (i, spec) in specs.into_iter().enumerate() {
            let px = spec.camera.width as usize * spec.camera.height as usize;
            if spec.parent.len() != px
                || spec
                    .parent
                    .iter()
                    .any(|&p| p as usize >= self.width * self.height)
            {
                return Err(ModelError::Mismatch(format!(
                    "view {i}: {} parent pixels for {px} pixels, or one outside the {}×{} image",
                    spec.parent.len(),
                    self.width,
                    self.height
                )));
            }
            if !(spec.weight.is_finite() && spec.weight > 0.0) {
                return Err(ModelError::Mismatch(format!(
                    "view {i}: weight {} is not a finite number > 0",
                    spec.weight
                )));
            }
            let mut chain = OccChain::default();
            chain.push(self.occ_transition);
            let model = DepthModel {
                shapes: self.shapes.clone(),
                halves: self.halves.clone(),
                raster: Rasterizer::new(&spec.camera)?,
                width: spec.camera.width as usize,
                height: spec.camera.height as usize,
                config: self.config,
                tables: self.tables.clone(),
                kin: self.kin.clone(),
                occ_transition: self.occ_transition,
                chain,
                path: if self.is_incremental() {
                    Box::new(Incremental) as Box<dyn ScoringPath<K>>
                } else {
                    Box::new(Full)
                },
                team: Arc::clone(&self.team),
                views: Vec::new(),
                views_frame: 0,
            };
            let terms = model.observe(&spec.depth)?;
            let template = model.initial_aux(1).remove(0);
            self.views.push(View {
                model,
                terms,
                weight: spec.weight,
                parent: spec.parent,
                template,
            });
        }
        Ok(())
    }
}

impl<K: Kinematics> DepthModel<K> {
    /// The number of finer views set for the current frame.
    pub fn view_count(&self) -> usize {
        self.views.len()
    }

    /// Σ weight · log-likelihood of `state` over the views (0 without
    /// views), on the particle's view caches (reset when they belong to an
    /// older frame's views).
    pub(super) fn score_views(&self, cache: &mut ParticleCache, state: &K::State) -> f64 {
        if self.views.is_empty() {
            return 0.0;
        }
        if cache.views_frame != self.views_frame || cache.views.len() != self.views.len() {
            // The previous frame's posterior (epoch now − 1) of each view
            // pixel's whole-image pixel, which the view's one-step chain
            // then predicts into this frame.
            let before = self.chain.epoch().saturating_sub(1);
            cache.views.clear();
            for v in &self.views {
                let mut vc = v.template.clone();
                let values: Vec<f32> = v
                    .parent
                    .iter()
                    .map(|&p| cache.occ.value_at(p as usize, before, &self.chain))
                    .collect();
                vc.occ = OccImage::from_values(v.model.width, v.model.height, &values);
                cache.views.push(vc);
            }
            cache.views_frame = self.views_frame;
        }
        let mut total = 0.0;
        for (v, vc) in self.views.iter().zip(cache.views.iter_mut()) {
            let m = &v.model;
            let ll = m
                .path
                .score_one(m, vc, state, &v.terms, &m.chain, !vc.scored);
            total += v.weight * ll;
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth_model::{ModelConfig, RigidState, Scoring};
    use crate::test_scene::{batch_call, jitter, observation, scene};
    use cpf::Model;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A view that is the whole image again, with the whole image's
    /// observation, scores exactly what the whole image does: a particle's
    /// log-likelihood with it is (1 + weight) times the one without, over
    /// frames (the view's occlusion taken from the whole image's) and the
    /// blocks of a frame (incrementally), in both CPU scoring paths.
    #[test]
    fn a_view_of_the_whole_image_scales_the_log_likelihood() {
        let (shapes, gt, cam) = scene();
        let n = 8;
        let weight = 0.5;
        for full in [false, true] {
            let make = || {
                let s = if full {
                    Scoring::Full
                } else {
                    Scoring::Incremental
                };
                DepthModel::new(&shapes, &cam, ModelConfig::default(), s).unwrap()
            };
            let scoring = if full { "full" } else { "incremental" };
            let (mut plain, mut viewed) = (make(), make());
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            let mut states: Vec<RigidState> = (0..n)
                .map(|_| RigidState::at_rest(&jitter(&gt, &mut rng, 0.01)))
                .collect();
            let (mut aux_p, mut aux_v) = (plain.initial_aux(n), viewed.initial_aux(n));
            let px = (cam.width * cam.height) as usize;
            for frame in 0..3u64 {
                plain.begin_frame(1.0 / 30.0);
                viewed.begin_frame(1.0 / 30.0);
                let depth = observation(&shapes, &gt, &cam, frame);
                let (obs_p, obs_v) = (
                    plain.observe(&depth).unwrap(),
                    viewed.observe(&depth).unwrap(),
                );
                viewed
                    .set_views(vec![ViewSpec {
                        camera: cam,
                        depth: depth.clone(),
                        weight,
                        parent: (0..px as u32).collect(),
                    }])
                    .unwrap();
                assert_eq!(viewed.view_count(), 1);
                for block in 0..4 {
                    if block > 0 {
                        let j = block % shapes.len();
                        for s in states.iter_mut() {
                            let p = s.bodies[j].pose;
                            s.bodies[j].pose = jitter(&[p], &mut rng, 0.02)[0];
                        }
                    }
                    let lp = batch_call(&plain, &obs_p, frame, block, &states, &mut aux_p);
                    let lv = batch_call(&viewed, &obs_v, frame, block, &states, &mut aux_v);
                    for (a, b) in lp.iter().zip(&lv) {
                        assert!(a.is_finite() && *a != 0.0, "{scoring}: {a}");
                        let want = (1.0 + weight) * a;
                        assert!(
                            (b - want).abs() <= 1e-9 * want.abs(),
                            "{scoring} frame {frame} block {block}: {b} vs {want}"
                        );
                    }
                }
                plain.end_frame(&obs_p, &states, &mut aux_p).unwrap();
                viewed.end_frame(&obs_v, &states, &mut aux_v).unwrap();
            }
            // The occlusion memory moved off its initial value somewhere,
            // so the later frames checked the view's inherited occlusion.
            let o = plain.occlusion(&aux_p[0]);
            assert!(o.iter().any(|&v| v > 0.5), "{scoring}");
        }
    }

    #[test]
    fn bad_views_are_refused() {
        let (shapes, _, cam) = scene();
        let mut m =
            DepthModel::new(&shapes, &cam, ModelConfig::default(), Scoring::Incremental).unwrap();
        let px = (cam.width * cam.height) as usize;
        let spec = |weight: f64, parent: Vec<u32>| ViewSpec {
            camera: cam,
            depth: vec![1.0; px],
            weight,
            parent,
        };
        assert!(
            m.set_views(vec![spec(0.0, (0..px as u32).collect())])
                .is_err()
        );
        assert!(
            m.set_views(vec![spec(f64::NAN, (0..px as u32).collect())])
                .is_err()
        );
        assert!(m.set_views(vec![spec(1.0, vec![0; px - 1])]).is_err());
        assert!(m.set_views(vec![spec(1.0, vec![px as u32; px])]).is_err());
        assert!(
            m.set_views(vec![spec(1.0, (0..px as u32).collect())])
                .is_ok()
        );
        assert!(m.set_views(Vec::new()).is_ok());
        assert_eq!(m.view_count(), 0);
    }
}
