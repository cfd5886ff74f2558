//! The tracking likelihood with the depth images rendered on a batch
//! renderer (wgpu): [`GpuScoring`], used by [`crate::rigid_model::RigidModel`]
//! when it is built with [`crate::rigid_model::RigidModel::with_renderer`].
//!
//! # What runs where
//! The pixel likelihood needs each particle's own per-pixel occlusion
//! probabilities, so a GPU-side reduction with one shared scoring function
//! (depth-render's `reduce_batch`) cannot evaluate it. Instead, per filter
//! block:
//! 1. every particle's boxes are rendered, whole image, in **one**
//!    [`BatchRenderer::render_batch`] call (hypothesis-major: particle `i`'s
//!    boxes are poses `i·n_obj .. (i+1)·n_obj`) and read back into a reused
//!    buffer;
//! 2. each particle is scored on the CPU (rayon, in parallel over particles)
//!    exactly as the CPU full likelihood does
//!    ([`crate::rigid_model::LikelihoodMode::Full`]): the occlusion prediction
//!    at the frame's first evaluation, then [`FrameTerms::log_terms_row`] over
//!    the rows of the particle's footprint rectangle (the union of its boxes'
//!    footprints), summed in f64 row by row.
//!
//! After the frame's last block ([`GpuScoring::end_frame`]) the final
//! particles are rendered once more and each pixel of the footprint
//! rectangle gets the occlusion posterior ([`FrameTerms::ratios`]).
//!
//! The scores therefore equal the CPU full mode's wherever the two renderers
//! produce the same depth; they differ only at the few edge pixels where the
//! GPU's fill rule and the CPU rasteriser's disagree (about 0.002–0.007 % of
//! pixels in depth-render's parity tests).
//!
//! # Particle state
//! The occlusion arrays live here, one per cache slot ([`CacheSlot`], the
//! particle's aux data), shared copy-on-write: resampling duplicates a slot,
//! and at the next call the duplicate gets a free slot and a shared copy,
//! as in the CPU model's cache pool.
//!
//! # Cost
//! Every block re-renders every particle's whole image and reads it back
//! (72 times a frame for 12 boxes with per-coordinate blocks), where the
//! incremental CPU likelihood re-renders only the moved box's rectangle. On
//! software adapters (llvmpipe, lavapipe) this is slower than the CPU paths;
//! its speed on a real GPU has not been measured.

use std::sync::{Arc, Mutex, MutexGuard};

use cpf::{Batch, BoxError};
use depth_render::pose::{PoseMatrix, RenderPose};
use depth_render::raster::footprint_matrix;
use depth_render::rect::PixelRect;
use depth_render::{BackendInfo, BatchRenderer, Camera, NO_SURFACE, RenderError, Renderer, Shape};
use nalgebra::Vector3;
use rayon::prelude::*;

use crate::likelihood::FrameTerms;
use crate::rigid_model::{CacheSlot, RigidState};

/// Most depth pixels read back per [`BatchRenderer::render_batch`] call
/// (2²⁵ f32 = 128 MiB). A block whose particles need more (e.g. a
/// 2000-particle PF at 320×240) is rendered in several calls of at most this
/// size; a CPF block (tens of particles) is always one call.
pub const MAX_READBACK_PIXELS: usize = 1 << 25;

/// One cache slot's state: its occlusion probabilities and the frame whose
/// occlusion prediction has been applied.
#[derive(Debug, Clone)]
struct SlotState {
    occ: Arc<Vec<f32>>,
    predicted: Option<u64>,
}

/// Everything behind the mutex (rendering takes `&mut`).
#[derive(Debug)]
struct Inner {
    renderer: Renderer,
    /// Pose matrices of the particles being rendered (reused).
    poses: Vec<PoseMatrix>,
    /// Read-back depth, particle-major (reused, never shrunk).
    depth: Vec<f32>,
    /// Per cache slot.
    slots: Vec<SlotState>,
}

/// A batch renderer plus the per-particle occlusion state, scoring whole
/// batches of particles (see the module docs).
#[derive(Debug)]
pub struct GpuScoring {
    camera: Camera,
    shapes: Vec<Shape>,
    halves: Vec<Vector3<f64>>,
    info: BackendInfo,
    inner: Mutex<Inner>,
}

impl GpuScoring {
    /// Scoring of boxes `shapes` seen by `camera` (already downsampled) with
    /// `renderer`, for `particles` cache slots whose occlusion probabilities
    /// start at `initial_occlusion`.
    pub fn new(
        renderer: Renderer,
        camera: &Camera,
        shapes: &[Shape],
        particles: usize,
        initial_occlusion: f64,
    ) -> Result<GpuScoring, RenderError> {
        camera.validate()?;
        for (i, s) in shapes.iter().enumerate() {
            s.validate(&format!("objects[{i}].shape"))?;
        }
        let max = renderer.max_dimension();
        if camera.width > max || camera.height > max {
            return Err(RenderError::invalid(
                "camera",
                format!(
                    "{}×{} exceeds the renderer's maximum image side {max}",
                    camera.width, camera.height
                ),
            ));
        }
        let occ = Arc::new(vec![initial_occlusion as f32; camera.pixel_count()]);
        let slot = SlotState {
            occ,
            predicted: None,
        };
        Ok(GpuScoring {
            camera: *camera,
            shapes: shapes.to_vec(),
            halves: shapes.iter().map(|s| s.half_extents()).collect(),
            info: renderer.info(),
            inner: Mutex::new(Inner {
                renderer,
                poses: Vec::new(),
                depth: Vec::new(),
                slots: vec![slot; particles.max(1)],
            }),
        })
    }

    /// What the renderer runs on (backend, adapter).
    pub fn info(&self) -> &BackendInfo {
        &self.info
    }

    /// A copy of the occlusion probabilities of cache slot `slot`.
    pub fn occlusion(&self, slot: CacheSlot) -> Option<Vec<f32>> {
        let inner = self.inner.lock().ok()?;
        inner.slots.get(slot.0).map(|s| s.occ.to_vec())
    }

    fn lock(&self) -> Result<MutexGuard<'_, Inner>, BoxError> {
        self.inner
            .lock()
            .map_err(|_| "the GPU scoring state was poisoned by an earlier panic".into())
    }

    /// Writes every particle's log-likelihood into `out` (see the module
    /// docs); `transition` is `(p(occ | vis), p(occ | occ))` over the
    /// current frame interval, applied once per frame and particle.
    pub fn log_likelihoods(
        &self,
        obs: &FrameTerms,
        batch: Batch<'_, RigidState, CacheSlot>,
        transition: (f32, f32),
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        let frame = batch.frame;
        let states = batch.states;
        self.for_each_rendered(states, batch.aux, out, |slot, poses, depth, row| {
            if slot.predicted != Some(frame) {
                let (a, b) = transition;
                for o in Arc::make_mut(&mut slot.occ).iter_mut() {
                    *o = a + (b - a) * *o;
                }
                slot.predicted = Some(frame);
            }
            let Some(rect) = self.footprint(poses) else {
                return 0.0;
            };
            let w = self.camera.width as usize;
            let mut total = 0.0f64;
            for y in rect.y0 as usize..=rect.y1 as usize {
                let (lo, hi) = (y * w + rect.x0 as usize, y * w + rect.x1 as usize + 1);
                row.resize(hi - lo, 0.0);
                total += obs.log_terms_row(lo, &depth[lo..hi], &slot.occ[lo..hi], row);
            }
            total
        })
    }

    /// Replaces each final particle's occlusion probabilities by their
    /// posterior at the pixels of its footprint rectangle where it renders a
    /// surface and the observation is valid.
    pub fn end_frame(
        &self,
        obs: &FrameTerms,
        states: &[RigidState],
        aux: &mut [CacheSlot],
    ) -> Result<(), BoxError> {
        let mut scratch = vec![0.0; states.len()];
        self.for_each_rendered(states, aux, &mut scratch, |slot, poses, depth, _| {
            let Some(rect) = self.footprint(poses) else {
                return 0.0;
            };
            let w = self.camera.width as usize;
            let occ = Arc::make_mut(&mut slot.occ);
            for y in rect.y0 as usize..=rect.y1 as usize {
                for i in y * w + rect.x0 as usize..=y * w + rect.x1 as usize {
                    if let Some(r) = obs.ratios(i, depth[i]) {
                        occ[i] = r.posterior(occ[i]);
                    }
                }
            }
            0.0
        })
    }

    /// The union of the footprints of one particle's boxes (the rectangle
    /// the CPU full likelihood scores).
    fn footprint(&self, poses: &[PoseMatrix]) -> Option<PixelRect> {
        poses.iter().zip(&self.halves).fold(None, |acc, (m, h)| {
            PixelRect::union_opt(acc, footprint_matrix(&self.camera, h, m))
        })
    }

    /// Renders every particle of `states` (in batches of at most
    /// [`MAX_READBACK_PIXELS`], normally one) and runs
    /// `f(slot, poses, depth, row_scratch)` for each, in parallel, writing
    /// its result to `out[i]`.
    fn for_each_rendered<F>(
        &self,
        states: &[RigidState],
        aux: &mut [CacheSlot],
        out: &mut [f64],
        f: F,
    ) -> Result<(), BoxError>
    where
        F: Fn(&mut SlotState, &[PoseMatrix], &[f32], &mut Vec<f32>) -> f64 + Sync,
    {
        let n = states.len();
        if aux.len() != n || out.len() != n {
            return Err(format!(
                "{n} particles but {} aux entries and {} outputs",
                aux.len(),
                out.len()
            )
            .into());
        }
        let n_obj = self.shapes.len();
        if let Some(i) = states.iter().position(|s| s.bodies().len() != n_obj) {
            return Err(format!(
                "particle {i} has {} bodies, the model tracks {n_obj}",
                states[i].bodies().len()
            )
            .into());
        }
        let mut guard = self.lock()?;
        let Inner {
            renderer,
            poses,
            depth,
            slots,
        } = &mut *guard;
        unique_slots(slots, aux)?;
        // One exclusive borrow per particle, in particle order.
        let mut by_slot: Vec<Option<&mut SlotState>> = slots.iter_mut().map(Some).collect();
        let mut mine: Vec<&mut SlotState> = Vec::with_capacity(n);
        for (i, a) in aux.iter().enumerate() {
            let s = by_slot[a.0]
                .take()
                .ok_or_else(|| format!("particle {i} shares cache slot {}", a.0))?;
            mine.push(s);
        }
        let px = self.camera.pixel_count();
        let chunk = (MAX_READBACK_PIXELS / px).max(1);
        let mut start = 0;
        while start < n {
            let end = n.min(start + chunk);
            let m = end - start;
            poses.clear();
            for s in &states[start..end] {
                poses.extend(s.bodies().iter().map(|b| b.pose.pose_matrix()));
            }
            if depth.len() < m * px {
                depth.resize(m * px, NO_SURFACE);
            }
            let tiles = &mut depth[..m * px];
            renderer
                .render_batch(&self.camera, &self.shapes, poses, tiles)
                .map_err(|e| format!("rendering {m} particles: {e}"))?;
            let (tiles, poses) = (&*tiles, &*poses);
            mine[start..end]
                .par_iter_mut()
                .zip(out[start..end].par_iter_mut())
                .enumerate()
                .for_each_init(Vec::new, |row, (j, (slot, o))| {
                    *o = f(
                        slot,
                        &poses[j * n_obj..(j + 1) * n_obj],
                        &tiles[j * px..(j + 1) * px],
                        row,
                    );
                });
            start = end;
        }
        Ok(())
    }
}

/// Gives every particle its own slot: a duplicate left by resampling gets a
/// free slot (or a new one) holding a shared copy of its parent's state.
fn unique_slots(slots: &mut Vec<SlotState>, aux: &mut [CacheSlot]) -> Result<(), BoxError> {
    let len = slots.len();
    let mut used = vec![false; len];
    let mut dups = Vec::new();
    for (i, a) in aux.iter().enumerate() {
        if a.0 >= len {
            return Err(format!("particle {i} names cache slot {} of {len}", a.0).into());
        }
        if used[a.0] {
            dups.push(i);
        } else {
            used[a.0] = true;
        }
    }
    let mut free = (0..len).filter(|&s| !used[s]);
    for i in dups {
        let copy = slots[aux[i].0].clone();
        let dst = match free.next() {
            Some(d) => {
                slots[d] = copy;
                d
            }
            None => {
                slots.push(copy);
                slots.len() - 1
            }
        };
        aux[i] = CacheSlot(dst);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rigid_model::{LikelihoodMode, ModelConfig, RigidModel};
    use crate::test_scene::{batch_call as scores, jitter, observation, scene};
    use cpf::Model;
    use depth_render::WgpuRenderer;
    use nalgebra::Isometry3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn full_config() -> ModelConfig {
        ModelConfig {
            mode: LikelihoodMode::Full,
            ..Default::default()
        }
    }

    /// Particle poses: `n` jittered copies of `gt`.
    fn particles(
        gt: &[Isometry3<f64>],
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<Isometry3<f64>>> {
        (0..n).map(|_| jitter(gt, rng, 0.01)).collect()
    }

    fn states_of(poses: &[Vec<Isometry3<f64>>]) -> Vec<RigidState> {
        poses.iter().map(|p| RigidState::at_rest(p)).collect()
    }

    /// Moves object `block % n_obj` of every particle (as a CPF block does);
    /// block 5 jumps far (off-screen or onto another box).
    fn move_one(poses: &mut [Vec<Isometry3<f64>>], block: usize, rng: &mut ChaCha8Rng) {
        let j = block % poses[0].len();
        let step = if block == 5 { 0.8 } else { 0.01 };
        for p in poses.iter_mut() {
            p[j] = jitter(&[p[j]], rng, step)[0];
        }
    }

    #[test]
    fn batch_path_on_the_cpu_backend_equals_cpu_full_mode() {
        // The batch path's logic (slots, duplicates after resampling,
        // occlusion prediction, posterior) checked without any GPU: through
        // depth-render's CPU batch backend, whose tiles are the rasteriser's
        // own depths, it must give the CPU full mode's numbers.
        let (shapes, gt, cam) = scene();
        let n = 10;
        let cpu = RigidModel::new(&shapes, &cam, full_config(), n).unwrap();
        let batch =
            RigidModel::with_renderer(&shapes, &cam, full_config(), n, Renderer::cpu()).unwrap();
        let gpu = batch.gpu().expect("batch scoring is set");
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut poses = particles(&gt, n, &mut rng);
        let (mut aux_c, mut aux_b) = (RigidModel::initial_aux(n), RigidModel::initial_aux(n));
        for frame in 0..3u64 {
            let depth = observation(&shapes, &gt, &cam, frame);
            let (obs_c, obs_b) = (cpu.observe(&depth).unwrap(), batch.observe(&depth).unwrap());
            for block in 0..7 {
                if block > 0 {
                    move_one(&mut poses, block, &mut rng);
                }
                let states = states_of(&poses);
                let lc = scores(&cpu, &obs_c, frame, block, &states, &mut aux_c);
                let lb = scores(&batch, &obs_b, frame, block, &states, &mut aux_b);
                for (a, b) in lc.iter().zip(&lb) {
                    assert!(a.is_finite());
                    assert_eq!(
                        a.to_bits(),
                        b.to_bits(),
                        "frame {frame} block {block}: {a} vs {b}"
                    );
                }
                if block == 3 {
                    let parents: Vec<usize> = (0..n).map(|i| i / 2).collect();
                    poses = parents.iter().map(|&p| poses[p].clone()).collect();
                    aux_c = parents.iter().map(|&p| aux_c[p]).collect();
                    aux_b = parents.iter().map(|&p| aux_b[p]).collect();
                }
            }
            let states = states_of(&poses);
            cpu.end_frame(&obs_c, &states, &mut aux_c).unwrap();
            batch.end_frame(&obs_b, &states, &mut aux_b).unwrap();
            for (a, b) in aux_c.iter().zip(&aux_b) {
                let oc = cpu.cache(*a).unwrap();
                assert_eq!(oc.occlusion(), gpu.occlusion(*b).unwrap().as_slice());
            }
        }
        // The occlusion posterior moved where the occluder is.
        assert!(gpu.occlusion(aux_b[0]).unwrap().iter().any(|&o| o > 0.5));
    }

    #[test]
    fn batch_renderer_requires_the_full_likelihood() {
        let (shapes, _, cam) = scene();
        let r =
            RigidModel::with_renderer(&shapes, &cam, ModelConfig::default(), 4, Renderer::cpu());
        let Err(e) = r else {
            panic!("the incremental likelihood was accepted with a batch renderer");
        };
        assert!(e.to_string().starts_with("likelihood:"), "{e}");
    }

    #[test]
    fn a_slot_out_of_range_is_an_error() {
        let (shapes, gt, cam) = scene();
        let m =
            RigidModel::with_renderer(&shapes, &cam, full_config(), 2, Renderer::cpu()).unwrap();
        let obs = m.observe(&observation(&shapes, &gt, &cam, 0)).unwrap();
        let states = vec![RigidState::at_rest(&gt); 2];
        let mut aux = vec![CacheSlot(0), CacheSlot(7)];
        let mut out = vec![0.0; 2];
        let d = m.noise_dim();
        let (noise, sampled) = (vec![0.0; 2 * d], vec![false; d]);
        let r = m.log_likelihoods(
            &obs,
            Batch {
                frame: 0,
                block: 0,
                num_blocks: 1,
                coords: &[0],
                sampled: &sampled,
                states: &states,
                previous: &states,
                noise: &noise,
                aux: &mut aux,
            },
            &mut out,
        );
        assert!(r.unwrap_err().to_string().contains("slot 7"));
    }

    /// The shared wgpu renderer for the tests below, or `None` (skip) when
    /// there is no adapter and `CPF_REQUIRE_WGPU` is unset.
    fn wgpu_or_skip() -> Option<WgpuRenderer> {
        let require = std::env::var("CPF_REQUIRE_WGPU").is_ok_and(|v| !v.is_empty() && v != "0");
        match WgpuRenderer::new() {
            Ok(g) => Some(g),
            Err(e) if require => {
                panic!("CPF_REQUIRE_WGPU is set but the wgpu backend is unavailable: {e}")
            }
            Err(e) => {
                eprintln!(
                    "\n!!!!!!!! SKIPPING wgpu test: no wgpu adapter ({e}). Set CPF_REQUIRE_WGPU=1 to make this fail. !!!!!!!!\n"
                );
                None
            }
        }
    }

    #[test]
    fn wgpu_scores_equal_cpu_full_mode_up_to_edge_pixels() {
        let Some(g) = wgpu_or_skip() else {
            return;
        };
        let mut probe = wgpu_or_skip().expect("a second wgpu device");
        eprintln!("wgpu scoring test on: {}", g.info());
        let (shapes, gt, cam) = scene();
        let n = 12;
        let cpu = RigidModel::new(&shapes, &cam, full_config(), n).unwrap();
        let on_gpu =
            RigidModel::with_renderer(&shapes, &cam, full_config(), n, Renderer::Wgpu(Box::new(g)))
                .unwrap();
        let gpu = on_gpu.gpu().expect("batch scoring is set");
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut poses = particles(&gt, n, &mut rng);
        let (mut aux_c, mut aux_g) = (RigidModel::initial_aux(n), RigidModel::initial_aux(n));
        let depth = observation(&shapes, &gt, &cam, 0);
        let (obs_c, obs_g) = (
            cpu.observe(&depth).unwrap(),
            on_gpu.observe(&depth).unwrap(),
        );
        let px = cam.pixel_count();
        // Per particle: (pixel, cpu depth, wgpu depth) where they differ.
        let differing = |poses: &[Vec<Isometry3<f64>>], probe: &mut WgpuRenderer| {
            let flat: Vec<Isometry3<f64>> = poses.iter().flatten().copied().collect();
            let mut g = vec![0.0; poses.len() * px];
            probe.render_batch(&cam, &shapes, &flat, &mut g).unwrap();
            let mut c = vec![0.0; px];
            poses
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    cpu.render(p, &mut c).unwrap();
                    (0..px)
                        .filter(|&k| c[k] != g[i * px + k])
                        .map(|k| (k, c[k], g[i * px + k]))
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>()
        };
        let (mut worst, mut edges, mut tiny, mut checked) = (0.0f64, 0, 0, 0);
        for block in 0..4 {
            if block > 0 {
                move_one(&mut poses, block, &mut rng);
            }
            let states = states_of(&poses);
            let lc = scores(&cpu, &obs_c, 0, block, &states, &mut aux_c);
            let lg = scores(&on_gpu, &obs_g, 0, block, &states, &mut aux_g);
            let diff = differing(&poses, &mut probe);
            for i in 0..n {
                // Both totals are f64 sums of the same f32 terms except at
                // the pixels where the two renderers' depths differ, so the
                // totals may differ by at most the sum of those pixels' term
                // changes (with this particle's occlusion probabilities),
                // plus f64 rounding. A wrong tile, rectangle or occlusion
                // array would break this at once.
                let occ = gpu.occlusion(aux_g[i]).unwrap();
                let explained: f64 = diff[i]
                    .iter()
                    .map(|&(k, c, g)| {
                        (obs_g.log_term(k, g, occ[k]) - obs_g.log_term(k, c, occ[k])).abs() as f64
                    })
                    .sum();
                let d = (lc[i] - lg[i]).abs();
                assert!(
                    d <= explained + 1e-9 * lc[i].abs().max(1.0),
                    "block {block} particle {i}: cpu {} wgpu {}, |Δ| {d} > {explained} from {} differing pixels",
                    lc[i],
                    lg[i],
                    diff[i].len()
                );
                worst = worst.max(d / lc[i].abs().max(1.0));
                for &(_, c, g) in &diff[i] {
                    // depth-render's parity criterion: coverage differs or
                    // depth differs by more than 1e-4 relative.
                    if !(c.is_finite() && g.is_finite()) || (c - g).abs() > 1e-4 * c.max(1.0) {
                        edges += 1;
                    } else {
                        tiny += 1;
                    }
                }
                checked += 1;
            }
        }
        eprintln!(
            "{checked} evaluations: worst relative |Δ log-likelihood| {worst:.2e}; {edges} edge pixels \
             and {tiny} pixels within 1e-4 relative depth of {} rendered",
            checked * px
        );
        // The renderers agree on all but a few edge pixels (depth-render's
        // parity tests measure 0.002–0.007 %): allow 0.05 %.
        assert!(
            edges as f64 <= 5e-4 * (checked * px) as f64,
            "{edges} edge pixels"
        );
        // Occlusion posteriors: equal except at the final render's differing pixels.
        let states = states_of(&poses);
        cpu.end_frame(&obs_c, &states, &mut aux_c).unwrap();
        on_gpu.end_frame(&obs_g, &states, &mut aux_g).unwrap();
        let diff = differing(&poses, &mut probe);
        for i in 0..n {
            let oc = cpu.cache(aux_c[i]).unwrap();
            let og = gpu.occlusion(aux_g[i]).unwrap();
            for (k, (a, b)) in oc.occlusion().iter().zip(&og).enumerate() {
                if !diff[i].iter().any(|&(j, _, _)| j == k) {
                    assert_eq!(a, b, "particle {i} pixel {k}");
                }
            }
        }
        assert!(gpu.occlusion(aux_g[0]).unwrap().iter().any(|&o| o > 0.5));
    }
}
