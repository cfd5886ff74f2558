//! CPU vs wgpu parity on random scenes, batch splitting, reductions and
//! awkward scenes (empty, camera inside a box, boxes behind the camera).
//!
//! Runs on whatever adapter wgpu finds (`WGPU_BACKEND=gl|vulkan` selects
//! Mesa's llvmpipe or lavapipe). With `CPF_REQUIRE_WGPU=1` (CI) a missing
//! adapter fails the tests; otherwise they print a loud message and skip.

mod common;

use std::sync::{LazyLock, Mutex};

use depth_render::{
    BatchRenderer, Camera, CpuRenderer, NO_SURFACE, Shape, WgpuRenderer, raster::Z_NEAR,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One shared device for all tests (they lock it, so they run one at a time).
static GPU: LazyLock<Mutex<Option<WgpuRenderer>>> = LazyLock::new(|| Mutex::new(open_gpu()));

fn open_gpu() -> Option<WgpuRenderer> {
    let require = std::env::var("CPF_REQUIRE_WGPU").is_ok_and(|v| !v.is_empty() && v != "0");
    match WgpuRenderer::new() {
        Ok(g) => {
            eprintln!("wgpu parity tests on: {}", g.info());
            Some(g)
        }
        Err(e) if require => {
            panic!("CPF_REQUIRE_WGPU is set but the wgpu backend is unavailable: {e}")
        }
        Err(e) => {
            eprintln!(
                "\n!!!!!!!! SKIPPING wgpu tests: no wgpu adapter ({e}). Set CPF_REQUIRE_WGPU=1 to make this fail. !!!!!!!!\n"
            );
            None
        }
    }
}

/// Runs `f` with the shared GPU renderer, or skips (see the module docs).
fn with_gpu(f: impl FnOnce(&mut WgpuRenderer)) {
    let mut guard = GPU.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(g) = guard.as_mut() {
        f(g);
    }
}

fn camera(w: u32, h: u32) -> Camera {
    Camera {
        width: w,
        height: h,
        fx: 1.1 * w as f64,
        fy: 1.1 * w as f64,
        cx: w as f64 / 2.0 - 0.3,
        cy: h as f64 / 2.0 + 0.2,
    }
}

fn random_pose(rng: &mut ChaCha8Rng, z: (f64, f64)) -> Isometry3<f64> {
    let t = Translation3::new(
        rng.random_range(-0.35..0.35),
        rng.random_range(-0.25..0.25),
        rng.random_range(z.0..z.1),
    );
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let r = UnitQuaternion::from_scaled_axis(
        axis.normalize() * rng.random_range(0.0..std::f64::consts::PI),
    );
    Isometry3::from_parts(t, r)
}

fn random_shapes(rng: &mut ChaCha8Rng, n: usize) -> Vec<Shape> {
    (0..n)
        .map(|_| Shape::Box {
            size: [
                rng.random_range(0.03..0.3),
                rng.random_range(0.03..0.3),
                rng.random_range(0.03..0.3),
            ],
        })
        .collect()
}

/// The parity check: differences only on edges, at 1e-4 relative depth.
fn count_differences(cam: &Camera, cpu: &[f32], gpu: &[f32], what: &str) -> usize {
    common::differences_on_edges(cam, cpu, gpu, 1e-4, what)
}

#[test]
fn random_scenes_match_the_cpu_backend() {
    with_gpu(|gpu| {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut cpu_r = CpuRenderer::new();
        let (mut total, mut differ) = (0usize, 0usize);
        for (w, h) in [(80, 60), (160, 120), (320, 240)] {
            let cam = camera(w, h);
            for n_obj in [1usize, 3, 12] {
                let n_hyp = 24;
                let shapes = random_shapes(&mut rng, n_obj);
                // A few hypotheses put boxes close to or across the camera plane.
                let poses: Vec<_> = (0..n_hyp * n_obj)
                    .map(|i| {
                        if i % 17 == 0 {
                            random_pose(&mut rng, (-0.1, 0.3))
                        } else {
                            random_pose(&mut rng, (0.6, 2.0))
                        }
                    })
                    .collect();
                let tile = cam.pixel_count();
                let mut a = vec![0.0; n_hyp * tile];
                let mut b = vec![0.0; n_hyp * tile];
                cpu_r.render_batch(&cam, &shapes, &poses, &mut a).unwrap();
                gpu.render_batch(&cam, &shapes, &poses, &mut b).unwrap();
                for k in 0..n_hyp {
                    let r = k * tile..(k + 1) * tile;
                    differ += count_differences(
                        &cam,
                        &a[r.clone()],
                        &b[r],
                        &format!("{w}x{h} {n_obj} boxes #{k}"),
                    );
                }
                total += a.len();
                assert!(a.iter().any(|v| v.is_finite()), "scenes are not empty");
            }
        }
        let frac = differ as f64 / total as f64;
        eprintln!(
            "parity: {differ} of {total} pixels differ ({:.4} %)",
            100.0 * frac
        );
        assert!(frac <= 0.0005, "{differ} of {total} pixels differ");
    });
}

#[test]
fn face_on_box_lands_where_the_intrinsics_predict() {
    with_gpu(|gpu| {
        // Front face at z = 1, x ∈ [-0.105, 0.105], y ∈ [-0.055, 0.055]:
        // columns 30..=50, rows 25..=35 of an 80×60 camera with c = (40, 30).
        let cam = Camera {
            width: 80,
            height: 60,
            fx: 100.0,
            fy: 100.0,
            cx: 40.0,
            cy: 30.0,
        };
        let mut d = vec![0.0; cam.pixel_count()];
        gpu.render_batch(
            &cam,
            &[Shape::Box {
                size: [0.21, 0.11, 0.4],
            }],
            &[Isometry3::translation(0.0, 0.0, 1.2)],
            &mut d,
        )
        .unwrap();
        for row in 0..60 {
            for col in 0..80 {
                let v = d[row * 80 + col];
                if (30..=50).contains(&col) && (25..=35).contains(&row) {
                    assert!((v - 1.0).abs() < 1e-5, "({col},{row}) {v}");
                } else {
                    assert_eq!(v, NO_SURFACE, "({col},{row})");
                }
            }
        }
    });
}

#[test]
fn split_batches_equal_single_renders() {
    with_gpu(|gpu| {
        let cam = camera(64, 48);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let shapes = random_shapes(&mut rng, 2);
        let n_hyp = 23;
        let poses: Vec<_> = (0..n_hyp * 2)
            .map(|_| random_pose(&mut rng, (0.7, 1.8)))
            .collect();
        let tile = cam.pixel_count();
        let mut whole = vec![0.0; n_hyp * tile];
        gpu.render_batch(&cam, &shapes, &poses, &mut whole).unwrap();
        // Atlas of 5 tiles: the batch is split into 5 submissions.
        gpu.set_max_atlas_pixels(5 * tile as u64);
        assert_eq!(gpu.batch_capacity(&cam), 5);
        let mut split = vec![0.0; n_hyp * tile];
        gpu.render_batch(&cam, &shapes, &poses, &mut split).unwrap();
        gpu.set_max_atlas_pixels(depth_render::gpu::MAX_ATLAS_PIXELS);
        // Tiles sit at different atlas positions in the two runs, so the
        // GPU's fixed-point snapping may move edge pixels: compare as parity.
        let mut differ = 0;
        for k in 0..n_hyp {
            let r = k * tile..(k + 1) * tile;
            differ += count_differences(
                &cam,
                &whole[r.clone()],
                &split[r.clone()],
                &format!("split #{k}"),
            );
            let mut one = vec![0.0; tile];
            gpu.render_batch(&cam, &shapes, &poses[2 * k..2 * k + 2], &mut one)
                .unwrap();
            differ += count_differences(&cam, &whole[r], &one, &format!("single #{k}"));
        }
        assert!(
            differ as f64 <= 0.0005 * (2 * whole.len()) as f64,
            "{differ} pixels differ"
        );
        assert!(whole.iter().filter(|v| v.is_finite()).count() > whole.len() / 20);
    });
}

#[test]
fn awkward_scenes() {
    with_gpu(|gpu| {
        let cam = camera(80, 60);
        let tile = cam.pixel_count();
        let mut cpu_r = CpuRenderer::new();
        // Empty scene: no objects, 3 hypotheses.
        let mut d = vec![0.0; 3 * tile];
        gpu.render_batch::<Isometry3<f64>>(&cam, &[], &[], &mut d)
            .unwrap();
        assert!(d.iter().all(|v| *v == NO_SURFACE));
        // Camera inside a 2 m cube: the inner walls; a box behind the camera;
        // a long box through the camera plane.
        let cases: Vec<(Shape, Isometry3<f64>)> = vec![
            (
                Shape::Box {
                    size: [2.0, 2.0, 2.0],
                },
                Isometry3::translation(0.1, -0.1, 0.2),
            ),
            (
                Shape::Box {
                    size: [0.5, 0.5, 0.5],
                },
                Isometry3::translation(0.0, 0.0, -1.0),
            ),
            (
                Shape::Box {
                    size: [0.2, 0.2, 3.0],
                },
                Isometry3::from_parts(
                    Translation3::new(0.0, 0.15, 0.4),
                    UnitQuaternion::from_euler_angles(0.1, 0.05, 0.0),
                ),
            ),
        ];
        for (i, (s, p)) in cases.iter().enumerate() {
            let mut a = vec![0.0; tile];
            let mut b = vec![0.0; tile];
            cpu_r.render_batch(&cam, &[*s], &[*p], &mut a).unwrap();
            gpu.render_batch(&cam, &[*s], &[*p], &mut b).unwrap();
            let n = count_differences(&cam, &a, &b, &format!("case {i}"));
            assert!(n <= tile / 100, "case {i}: {n} pixels differ");
            assert!(b.iter().all(|v| *v == NO_SURFACE || *v >= Z_NEAR as f32));
            if i == 1 {
                assert!(b.iter().all(|v| *v == NO_SURFACE));
            } else {
                assert!(
                    b.iter().filter(|v| v.is_finite()).count() > tile / 10,
                    "case {i}"
                );
            }
        }
        // Images larger than the adapter allows are an error naming the field.
        let max = gpu.max_dimension();
        let big = Camera {
            width: max + 1,
            ..cam
        };
        let mut one = vec![0.0; 1];
        let e = gpu
            .render_batch::<Isometry3<f64>>(&big, &[], &[], &mut one)
            .unwrap_err()
            .to_string();
        assert!(e.contains("camera.width"), "{e}");
    });
}
