//! The CPU rasteriser against an independent exact reference (parry3d's
//! cuboid ray cast), and the batch/rect/footprint APIs against each other.

mod common;

use common::differences_on_edges;
use depth_render::{
    BatchRenderer, Camera, CpuRenderer, NO_SURFACE, PixelRect, Rasterizer, RenderPose, Shape,
    Z_NEAR, cpu, footprint,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::Cuboid;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn camera() -> Camera {
    Camera {
        width: 64,
        height: 48,
        fx: 70.0,
        fy: 71.0,
        cx: 31.7,
        cy: 23.4,
    }
}

fn random_scene(rng: &mut ChaCha8Rng, n: usize, near: bool) -> (Vec<Shape>, Vec<Isometry3<f64>>) {
    let shapes = (0..n)
        .map(|_| Shape::Box {
            size: [
                rng.random_range(0.02..0.4),
                rng.random_range(0.02..0.4),
                rng.random_range(0.02..0.4),
            ],
        })
        .collect();
    let poses = (0..n)
        .map(|_| {
            let z = if near {
                rng.random_range(-0.2..0.4)
            } else {
                rng.random_range(0.5..2.5)
            };
            let t = Translation3::new(rng.random_range(-0.4..0.4), rng.random_range(-0.3..0.3), z);
            let axis = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            Isometry3::from_parts(
                t,
                UnitQuaternion::from_scaled_axis(
                    axis.normalize() * rng.random_range(0.0..std::f64::consts::PI),
                ),
            )
        })
        .collect();
    (shapes, poses)
}

/// Exact depth by ray casting from the near plane (non-solid: a ray that
/// starts inside a box sees its inner walls, as the rasteriser does).
fn ray_cast(cam: &Camera, shapes: &[Shape], poses: &[Isometry3<f64>]) -> Vec<f32> {
    let mut out = vec![NO_SURFACE; cam.pixel_count()];
    let cuboids: Vec<(Cuboid, Isometry3<f32>)> = shapes
        .iter()
        .zip(poses)
        .map(|(s, p)| (Cuboid::new(s.half_extents().cast::<f32>()), p.cast::<f32>()))
        .collect();
    for row in 0..cam.height {
        for col in 0..cam.width {
            let dir = Vector3::new(
                (col as f64 - cam.cx) / cam.fx,
                (row as f64 - cam.cy) / cam.fy,
                1.0,
            );
            let origin = Point3::from(dir * Z_NEAR);
            let ray = Ray::new(origin.cast::<f32>(), dir.cast::<f32>());
            let mut best = f32::INFINITY;
            for (c, iso) in &cuboids {
                if let Some(t) = c.cast_ray(iso, &ray, f32::MAX, false) {
                    best = best.min(Z_NEAR as f32 + t);
                }
            }
            out[(row * cam.width + col) as usize] = best;
        }
    }
    out
}

#[test]
fn rasteriser_matches_exact_ray_cast_on_random_scenes() {
    let cam = camera();
    let r = Rasterizer::new(&cam).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut total, mut differ, mut covered) = (0, 0, 0);
    for k in 0..40 {
        let near = k % 4 == 3; // every fourth scene has boxes at or behind the camera plane
        let (shapes, poses) = random_scene(&mut rng, 1 + k % 12, near);
        let mut d = vec![0.0; cam.pixel_count()];
        r.render(&shapes, &poses, &mut d).unwrap();
        let reference = ray_cast(&cam, &shapes, &poses);
        differ += differences_on_edges(&cam, &reference, &d, 2e-5, &format!("scene {k}"));
        total += d.len();
        covered += reference.iter().filter(|v| v.is_finite()).count();
        assert!(
            d.iter()
                .all(|v| *v == NO_SURFACE || (*v >= Z_NEAR as f32 && v.is_finite()))
        );
    }
    eprintln!("cpu vs ray cast: {differ} of {total} pixels differ");
    assert!(
        covered * 10 > total,
        "scenes are mostly empty: {covered} of {total}"
    );
    assert!(differ * 10000 <= total, "{differ} of {total} pixels differ");
}

#[test]
fn camera_inside_a_box_sees_the_inner_walls() {
    let cam = camera();
    let r = Rasterizer::new(&cam).unwrap();
    let shapes = [Shape::Box {
        size: [3.0, 2.0, 2.5],
    }];
    let poses = [Isometry3::from_parts(
        Translation3::new(0.2, -0.1, 0.3),
        UnitQuaternion::from_euler_angles(0.1, -0.2, 0.05),
    )];
    let mut d = vec![0.0; cam.pixel_count()];
    r.render(&shapes, &poses, &mut d).unwrap();
    let reference = ray_cast(&cam, &shapes, &poses);
    assert!(d.iter().all(|v| v.is_finite()));
    let n = differences_on_edges(&cam, &reference, &d, 2e-5, "inside");
    assert!(n <= 3, "{n}");
}

#[test]
fn batch_of_n_equals_n_single_renders() {
    let cam = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let n_obj = 5;
    let n_hyp = 37;
    let (shapes, _) = random_scene(&mut rng, n_obj, false);
    let mut poses = Vec::new();
    for h in 0..n_hyp {
        poses.extend(random_scene(&mut rng, n_obj, h % 5 == 0).1);
    }
    let tile = cam.pixel_count();
    let mut batch = vec![0.0; n_hyp * tile];
    CpuRenderer::new()
        .render_batch(&cam, &shapes, &poses, &mut batch)
        .unwrap();
    let r = Rasterizer::new(&cam).unwrap();
    for h in 0..n_hyp {
        let mut one = vec![0.0; tile];
        r.render(&shapes, &poses[h * n_obj..(h + 1) * n_obj], &mut one)
            .unwrap();
        assert_eq!(one[..], batch[h * tile..(h + 1) * tile], "hypothesis {h}");
    }
    // f32 poses give the same image up to f32 rounding of the pose.
    let poses32: Vec<Isometry3<f32>> = poses.iter().map(|p| p.cast()).collect();
    let mut batch32 = vec![0.0; n_hyp * tile];
    cpu::render_batch(&cam, &shapes, &poses32, &mut batch32).unwrap();
    let differ = (0..n_hyp)
        .map(|h| {
            let r = h * tile..(h + 1) * tile;
            differences_on_edges(&cam, &batch[r.clone()], &batch32[r], 1e-5, "f32")
        })
        .sum::<usize>();
    assert!(differ * 1000 <= batch.len(), "{differ}");
}

#[test]
fn rect_renders_equal_the_full_render_and_footprints_are_conservative() {
    let cam = camera();
    let r = Rasterizer::new(&cam).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for k in 0..30 {
        let (shapes, poses) = random_scene(&mut rng, 1 + k % 6, k % 3 == 0);
        let mut full = vec![0.0; cam.pixel_count()];
        r.render(&shapes, &poses, &mut full).unwrap();
        // Footprint of each object covers every pixel it renders alone.
        let mut union = None;
        for (s, p) in shapes.iter().zip(&poses) {
            let fp = footprint(&cam, s, p);
            assert_eq!(fp, r.footprint(s, p));
            let mut one = vec![0.0; cam.pixel_count()];
            r.render(&[*s], &[*p], &mut one).unwrap();
            for (i, v) in one.iter().enumerate() {
                if v.is_finite() {
                    let fp = fp.unwrap_or_else(|| {
                        panic!("scene {k}: object renders but has no footprint")
                    });
                    assert!(
                        fp.contains(i as u32 % cam.width, i as u32 / cam.width),
                        "scene {k}"
                    );
                }
            }
            union = PixelRect::union_opt(union, fp);
        }
        // Outside the union of footprints nothing renders.
        for (i, v) in full.iter().enumerate() {
            let inside =
                union.is_some_and(|u| u.contains(i as u32 % cam.width, i as u32 / cam.width));
            assert!(inside || *v == NO_SURFACE, "scene {k}");
        }
        // A random rectangle re-rendered into a stale buffer equals the full render inside.
        let x0 = rng.random_range(0..cam.width);
        let y0 = rng.random_range(0..cam.height);
        let rect = PixelRect::new(
            x0,
            y0,
            rng.random_range(x0..cam.width),
            rng.random_range(y0..cam.height),
        )
        .unwrap();
        let mut part: Vec<f32> = (0..cam.pixel_count()).map(|i| 0.5 + i as f32).collect();
        let before = part.clone();
        r.render_rect(&shapes, &poses, rect, &mut part).unwrap();
        for i in 0..part.len() {
            let (c, rw) = (i as u32 % cam.width, i as u32 / cam.width);
            if rect.contains(c, rw) {
                assert_eq!(part[i], full[i], "scene {k} ({c},{rw})");
            } else {
                assert_eq!(part[i], before[i]);
            }
        }
    }
}

/// One prepared box reused for several rectangles (what the tracker's
/// incremental renderer does): inside each, the pixels of the box's full
/// render; outside, untouched.
#[test]
fn a_prepared_box_draws_its_full_render_into_any_rectangle() {
    let cam = camera();
    let r = Rasterizer::new(&cam).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for k in 0..40 {
        // Every third scene has boxes crossing the near plane.
        let (shapes, poses) = random_scene(&mut rng, 1 + k % 4, k % 3 == 0);
        for (s, p) in shapes.iter().zip(&poses) {
            let mut full = vec![0.0; cam.pixel_count()];
            r.render(&[*s], &[*p], &mut full).unwrap();
            let prepared = r.prepare_box_matrix(&s.half_extents(), &p.pose_matrix());
            let stale: Vec<f32> = (0..cam.pixel_count())
                .map(|i| 0.3 + i as f32 * 1e-3)
                .collect();
            for _ in 0..3 {
                let x0 = rng.random_range(0..cam.width);
                let y0 = rng.random_range(0..cam.height);
                let x1 = rng.random_range(x0..cam.width);
                let y1 = rng.random_range(y0..cam.height);
                let rect = PixelRect::new(x0, y0, x1, y1).unwrap();
                let mut d = stale.clone();
                r.clear(rect, &mut d);
                r.draw_prepared(&prepared, rect, &mut d);
                for (i, v) in d.iter().enumerate() {
                    let (c, rw) = (i as u32 % cam.width, i as u32 / cam.width);
                    let want = if rect.contains(c, rw) {
                        full[i]
                    } else {
                        stale[i]
                    };
                    assert_eq!(v.to_bits(), want.to_bits(), "scene {k}, pixel ({c},{rw})");
                }
            }
        }
    }
    // The default prepared box draws nothing.
    let mut d = vec![1.0f32; cam.pixel_count()];
    r.draw_prepared(&Default::default(), PixelRect::full(&cam), &mut d);
    assert!(d.iter().all(|&v| v == 1.0));
}

#[test]
fn empty_scene_and_bad_batches() {
    let cam = camera();
    let mut r = CpuRenderer::new();
    let mut out = vec![0.0; 4 * cam.pixel_count()];
    r.render_batch::<Isometry3<f64>>(&cam, &[], &[], &mut out)
        .unwrap();
    assert!(out.iter().all(|v| *v == NO_SURFACE));
    let shapes = [Shape::Box { size: [0.1; 3] }];
    let poses = vec![Isometry3::<f64>::translation(0.0, 0.0, 1.0); 3];
    let e = r
        .render_batch(&cam, &shapes, &poses, &mut out)
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("poses:"), "{e}");
    let e = r
        .render_batch(&cam, &shapes, &poses, &mut out[..10])
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("out:"), "{e}");
    let bad = [Shape::Box {
        size: [0.1, 0.0, 0.1],
    }];
    let e = r
        .render_batch(&cam, &bad, &poses[..1], &mut out[..cam.pixel_count()])
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("shapes[0].size"), "{e}");
    let mut big = cam;
    big.width = depth_render::cpu::CPU_MAX_DIMENSION + 1;
    let e = r
        .render_batch::<Isometry3<f64>>(&big, &[], &[], &mut [])
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("camera.width"), "{e}");
}
