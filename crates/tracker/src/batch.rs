//! The batch-renderer scoring path ([`crate::depth_model::Scoring::Batch`]):
//! every particle's depth image rendered by a [`BatchRenderer`] (normally
//! wgpu) in one call per block, and scored on the CPU.
//!
//! # What runs where
//! The pixel likelihood needs each particle's own per-pixel occlusion
//! probabilities, so a GPU-side reduction with one shared scoring function
//! cannot evaluate it. Instead, per filter block:
//! 1. every particle's boxes are rendered, whole image, in **one**
//!    [`BatchRenderer::render_batch`] call (hypothesis-major: particle `i`'s
//!    boxes are poses `i·n_obj .. (i+1)·n_obj`) and read back into a reused
//!    buffer (`BatchRender::render_chunks`);
//! 2. each particle is scored on the model's threads exactly as the CPU
//!    full likelihood scores it, with the same cache and the same lazy
//!    occlusion prediction: only the depth comes from the batch.
//!
//! After the frame's last block the final particles are rendered once more
//! for the occlusion posterior.
//!
//! The scores therefore equal the CPU full path's wherever the two
//! renderers produce the same depth; they differ only at the few edge
//! pixels where the GPU's fill rule and the CPU rasteriser's disagree
//! (about 0.002–0.007 % of pixels in depth-render's parity tests).
//!
//! # Cost
//! Every block re-renders every particle's whole image and reads it back
//! (72 times a frame for 12 boxes with per-coordinate blocks), where the
//! incremental CPU likelihood re-renders only the moved box's rectangle. On
//! software adapters (llvmpipe, lavapipe) this is slower than the CPU paths;
//! its speed on a real GPU has not been measured.

use std::ops::Range;
use std::sync::Mutex;

use cpf::BoxError;
use depth_render::pose::{PoseMatrix, RenderPose};
use depth_render::{BackendInfo, BatchRenderer, Camera, NO_SURFACE, RenderError, Renderer, Shape};

use crate::kinematics::PosedBoxes;

/// Most depth pixels read back per [`BatchRenderer::render_batch`] call
/// (2²⁵ f32 = 128 MiB). A block whose particles need more (e.g. a
/// 2000-particle PF at 320×240) is rendered in several calls of at most this
/// size; a CPF block (tens of particles) is always one call.
pub const MAX_READBACK_PIXELS: usize = 1 << 25;

/// What rendering needs exclusive access to.
#[derive(Debug)]
struct Inner {
    renderer: Renderer,
    /// Pose matrices of the particles being rendered (reused).
    poses: Vec<PoseMatrix>,
    /// Read-back depth, particle-major (reused, never shrunk).
    depth: Vec<f32>,
}

/// A batch renderer with its reused buffers, rendering the particles of a
/// block (see the module docs).
#[derive(Debug)]
pub(crate) struct BatchRender {
    camera: Camera,
    shapes: Vec<Shape>,
    info: BackendInfo,
    /// Rendering takes `&mut` of the renderer and the buffers; a scoring
    /// call holds the lock for its whole batch.
    inner: Mutex<Inner>,
}

impl BatchRender {
    /// Rendering of boxes `shapes` seen by `camera` (already downsampled)
    /// with `renderer`; an error if the image is larger than the renderer
    /// can draw.
    pub(crate) fn new(
        renderer: Renderer,
        camera: &Camera,
        shapes: &[Shape],
    ) -> Result<BatchRender, RenderError> {
        camera.validate()?;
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
        Ok(BatchRender {
            camera: *camera,
            shapes: shapes.to_vec(),
            info: renderer.info(),
            inner: Mutex::new(Inner {
                renderer,
                poses: Vec::new(),
                depth: Vec::new(),
            }),
        })
    }

    /// What the renderer runs on (backend, adapter).
    pub(crate) fn info(&self) -> &BackendInfo {
        &self.info
    }

    /// Renders every particle of `states` (whole images, in batches of at
    /// most [`MAX_READBACK_PIXELS`], normally one) and calls
    /// `f(particles, depth)` for each batch: `depth` holds the images of
    /// `states[particles]`, one after the other.
    pub(crate) fn render_chunks<S: PosedBoxes>(
        &self,
        states: &[S],
        mut f: impl FnMut(Range<usize>, &[f32]),
    ) -> Result<(), BoxError> {
        let mut guard = self
            .inner
            .lock()
            .map_err(|_| "the batch renderer was poisoned by an earlier panic")?;
        let Inner {
            renderer,
            poses,
            depth,
        } = &mut *guard;
        let n = states.len();
        let px = self.camera.pixel_count();
        let chunk = (MAX_READBACK_PIXELS / px).max(1);
        let mut start = 0;
        while start < n {
            let end = n.min(start + chunk);
            let m = end - start;
            poses.clear();
            for s in &states[start..end] {
                poses.extend((0..s.box_count()).map(|i| s.box_pose(i).pose_matrix()));
            }
            if depth.len() < m * px {
                depth.resize(m * px, NO_SURFACE);
            }
            let tiles = &mut depth[..m * px];
            renderer
                .render_batch(&self.camera, &self.shapes, poses, tiles)
                .map_err(|e| format!("rendering {m} particles: {e}"))?;
            f(start..end, tiles);
            start = end;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth_model::{DepthModel, ModelConfig, ParticleCache, RigidState, Scoring};
    use crate::test_scene::{batch_call as scores, jitter, observation, scene, try_batch_call};
    use cpf::Model;
    #[cfg(feature = "wgpu")]
    use depth_render::WgpuRenderer;
    use nalgebra::Isometry3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn model(shapes: &[Shape], cam: &Camera, scoring: Scoring) -> DepthModel {
        DepthModel::new(shapes, cam, ModelConfig::default(), scoring).unwrap()
    }

    /// `parents[i]`'s cache for every particle `i` (as resampling does).
    fn resampled(aux: &[ParticleCache], parents: &[usize]) -> Vec<ParticleCache> {
        parents.iter().map(|&p| aux[p].clone()).collect()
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
        // The batch path's logic (caches, duplicates after resampling,
        // occlusion prediction, posterior) checked without any GPU: through
        // depth-render's CPU batch backend, whose tiles are the rasteriser's
        // own depths, it must give the CPU full mode's numbers.
        let (shapes, gt, cam) = scene();
        let n = 10;
        let mut cpu = model(&shapes, &cam, Scoring::Full);
        let mut batch = model(&shapes, &cam, Scoring::Batch(Renderer::cpu()));
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut poses = particles(&gt, n, &mut rng);
        let (mut aux_c, mut aux_b) = (cpu.initial_aux(n), batch.initial_aux(n));
        for frame in 0..3u64 {
            cpu.begin_frame(1.0 / 30.0);
            batch.begin_frame(1.0 / 30.0);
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
                    aux_c = resampled(&aux_c, &parents);
                    aux_b = resampled(&aux_b, &parents);
                }
            }
            let states = states_of(&poses);
            cpu.end_frame(&obs_c, &states, &mut aux_c).unwrap();
            batch.end_frame(&obs_b, &states, &mut aux_b).unwrap();
            for (a, b) in aux_c.iter().zip(&aux_b) {
                assert_eq!(cpu.occlusion(a), batch.occlusion(b));
            }
        }
        // The occlusion posterior moved where the occluder is.
        assert!(batch.occlusion(&aux_b[0]).iter().any(|&o| o > 0.5));
    }

    #[test]
    fn a_batch_larger_than_the_caches_is_an_error() {
        let (shapes, gt, cam) = scene();
        let mut m = model(&shapes, &cam, Scoring::Batch(Renderer::cpu()));
        m.begin_frame(1.0 / 30.0);
        let obs = m.observe(&observation(&shapes, &gt, &cam, 0)).unwrap();
        let states = vec![RigidState::at_rest(&gt); 3];
        let mut aux = m.initial_aux(2);
        let r = try_batch_call(&m, &obs, 0, 0, &states, &mut aux);
        assert!(r.unwrap_err().to_string().contains("2 caches"));
    }

    /// The shared wgpu renderer for the tests below, or `None` (skip) when
    /// there is no adapter and `CPF_REQUIRE_WGPU` is unset.
    #[cfg(feature = "wgpu")]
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

    #[cfg(feature = "wgpu")]
    #[test]
    fn wgpu_scores_equal_cpu_full_mode_up_to_edge_pixels() {
        let Some(g) = wgpu_or_skip() else {
            return;
        };
        let mut probe = wgpu_or_skip().expect("a second wgpu device");
        eprintln!("wgpu scoring test on: {}", g.info());
        let (shapes, gt, cam) = scene();
        let n = 12;
        let mut cpu = model(&shapes, &cam, Scoring::Full);
        let mut on_gpu = model(&shapes, &cam, Scoring::Batch(Renderer::Wgpu(Box::new(g))));
        cpu.begin_frame(1.0 / 30.0);
        on_gpu.begin_frame(1.0 / 30.0);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut poses = particles(&gt, n, &mut rng);
        let (mut aux_c, mut aux_g) = (cpu.initial_aux(n), on_gpu.initial_aux(n));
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
                let occ = on_gpu.occlusion(&aux_g[i]);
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
            let (oc, og) = (cpu.occlusion(&aux_c[i]), on_gpu.occlusion(&aux_g[i]));
            for (k, (a, b)) in oc.iter().zip(&og).enumerate() {
                if !diff[i].iter().any(|&(j, _, _)| j == k) {
                    assert_eq!(a, b, "particle {i} pixel {k}");
                }
            }
        }
        assert!(on_gpu.occlusion(&aux_g[0]).iter().any(|&o| o > 0.5));
    }
}
