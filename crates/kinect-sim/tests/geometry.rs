//! Projector shadows: side and width as geometry predicts, several objects
//! shadowing each other, and a differential check against exact ray casts
//! from the projector.

mod common;

use common::{AnalyticScene, Rect};
use depth_render::{Camera, NO_SURFACE};
use kinect_sim::{KinectConfig, KinectSim, projector_shadow_mask};

const B: f64 = 0.075;

fn only_shadows() -> KinectConfig {
    let mut c = KinectConfig::all_off();
    c.shadows.enabled = true;
    c
}

/// Runs of no-reading pixels on `row` directly left of column `left_edge`
/// and directly right of column `right_edge`.
fn hole_runs(
    out: &[f32],
    w: usize,
    row: usize,
    left_edge: usize,
    right_edge: usize,
) -> (usize, usize) {
    let line = &out[row * w..(row + 1) * w];
    let left = (0..left_edge)
        .rev()
        .take_while(|&u| line[u] == NO_SURFACE)
        .count();
    let right = (right_edge + 1..w)
        .take_while(|&u| line[u] == NO_SURFACE)
        .count();
    (left, right)
}

fn first_last_box_column(cam: &Camera, r: &Rect) -> (usize, usize) {
    let u0 = (cam.fx * r.x[0] / r.z + cam.cx).ceil() as usize;
    let u1 = (cam.fx * r.x[1] / r.z + cam.cx).floor() as usize;
    (u0, u1)
}

#[test]
fn box_shadow_falls_on_the_smaller_column_side_with_the_predicted_width() {
    let cam = Camera::KINECT_V1;
    let (z_box, z_wall) = (1.0, 1.5);
    let rect = Rect {
        z: z_box,
        x: [-0.1, 0.1],
        y: [-0.1, 0.1],
    };
    let ideal = AnalyticScene::wall(z_wall).with_rect(rect).render(&cam);
    let expected = cam.fx * B * (1.0 / z_box - 1.0 / z_wall); // 14.5 px
    let (u0, u1) = first_last_box_column(&cam, &rect);

    // Shadows alone.
    let out = KinectSim::new(only_shadows(), cam)
        .unwrap()
        .simulate(&ideal, 1, 0)
        .unwrap();
    for row in [200, 240, 280] {
        let (left, right) = hole_runs(&out, 640, row, u0, u1);
        eprintln!(
            "shadows only, row {row}: left {left} px, right {right} px, predicted {expected} px left"
        );
        assert!(
            (left as f64 - expected).abs() <= 1.0,
            "left shadow {left} px vs {expected}"
        );
        assert_eq!(right, 0, "no shadow on the larger-column side");
        // The box itself is fully seen.
        assert!((u0..=u1).all(|u| out[row * 640 + u].is_finite()));
    }

    // Full defaults: the window rule also eats the depth edge on the right
    // (a few pixels); on the left the hole is the shadow, which the fill
    // does not paint over.
    let sim = KinectSim::new(KinectConfig::default(), cam).unwrap();
    let (mut sum_l, mut sum_r, mut n) = (0.0, 0.0, 0.0);
    for frame in 0..3 {
        let out = sim.simulate(&ideal, 9, frame).unwrap();
        for row in (190..=290).step_by(10) {
            let (l, r) = hole_runs(&out, 640, row, u0, u1);
            sum_l += l as f64;
            sum_r += r as f64;
            n += 1.0;
        }
    }
    let (l, r) = (sum_l / n, sum_r / n);
    eprintln!(
        "defaults: mean hole left of the box {l:.1} px (predicted shadow {expected} px), right {r:.1} px"
    );
    assert!(r > 0.5 && r < 5.0, "dropout band at the right edge {r} px");
    assert!(
        (l - expected).abs() < 2.5,
        "left hole {l:.1} px vs shadow {expected} px"
    );
}

#[test]
fn several_objects_and_the_background_shadow_each_other() {
    let cam = Camera::KINECT_V1;
    let near = Rect {
        z: 0.8,
        x: [-0.05, 0.05],
        y: [-0.05, 0.05],
    };
    let mid = Rect {
        z: 1.2,
        x: [-0.3, 0.3],
        y: [-0.2, 0.2],
    };
    let ideal = AnalyticScene::wall(2.0)
        .with_rect(near)
        .with_rect(mid)
        .render(&cam);
    let out = KinectSim::new(only_shadows(), cam)
        .unwrap()
        .simulate(&ideal, 1, 0)
        .unwrap();
    let row = 240;
    // The near box shadows the middle box.
    let (n0, _) = first_last_box_column(&cam, &near);
    let (left, _) = hole_runs(&out, 640, row, n0, 639);
    let expected = cam.fx * B * (1.0 / 0.8 - 1.0 / 1.2);
    assert!(
        (left as f64 - expected).abs() <= 1.0,
        "near box shadow on mid box: {left} vs {expected}"
    );
    // The middle box shadows the wall.
    let (m0, _) = first_last_box_column(&cam, &mid);
    let (left, _) = hole_runs(&out, 640, row, m0, 639);
    let expected = cam.fx * B * (1.0 / 1.2 - 1.0 / 2.0);
    assert!(
        (left as f64 - expected).abs() <= 1.0,
        "mid box shadow on wall: {left} vs {expected}"
    );
}

/// Compares the row-warp shadow mask with exact ray casts from the
/// projector. The depth image only samples pixel centres, so the warp can
/// place a shadow edge only to within half a pixel: disagreements may sit
/// only on shadow boundaries (next to a pixel that the ray cast classifies
/// the other way), at most one per boundary and row.
fn assert_matches_ray_cast(scene: &AnalyticScene, cam: &Camera, what: &str) {
    let ideal = scene.render(cam);
    let mask = projector_shadow_mask(&ideal, cam, B, 0.05);
    let (w, h) = (cam.width as usize, cam.height as usize);
    let truth: Vec<bool> = (0..w * h)
        .map(|p| scene.shadowed_by_ray_cast(cam, B, (p % w) as f64, (p / w) as f64))
        .collect();
    let shadowed = truth.iter().filter(|&&s| s).count();
    assert!(shadowed > 100, "{what}: scene has no shadow to test");
    let mut total = 0;
    for y in 0..h {
        let (m, t) = (&mask[y * w..(y + 1) * w], &truth[y * w..(y + 1) * w]);
        let boundaries = t.windows(2).filter(|p| p[0] != p[1]).count();
        let mut wrong = 0;
        for x in 0..w {
            if m[x] != t[x] {
                let near_edge = (x > 0 && t[x - 1] != t[x]) || (x + 1 < w && t[x + 1] != t[x]);
                assert!(
                    near_edge,
                    "{what}: pixel ({x}, {y}) disagrees away from any shadow boundary"
                );
                wrong += 1;
            }
        }
        assert!(
            wrong <= boundaries,
            "{what}: row {y} has {wrong} disagreements at {boundaries} boundaries"
        );
        total += wrong;
    }
    eprintln!(
        "{what}: {shadowed} shadowed pixels by ray cast; the warp disagrees on {total}, all on boundaries"
    );
}

#[test]
fn row_warp_shadows_match_ray_casts_from_the_projector() {
    let cam = Camera::KINECT_V1;
    let boxes = [
        Rect {
            z: 0.8,
            x: [-0.05, 0.05],
            y: [-0.05, 0.05],
        },
        Rect {
            z: 1.2,
            x: [-0.3, 0.3],
            y: [-0.2, 0.2],
        },
        Rect {
            z: 0.7,
            x: [0.15, 0.16],
            y: [-0.2, 0.1],
        }, // a thin pole
        Rect {
            z: 0.95,
            x: [-0.6, -0.45],
            y: [0.1, 0.3],
        },
    ];
    let mut flat = AnalyticScene::wall(2.0);
    let mut tilted = AnalyticScene::wall_tilted_in_x(&cam, 1.4, 3.0);
    let mut tilted_back = AnalyticScene::wall_tilted_in_x(&cam, 3.0, 1.4);
    for b in boxes {
        flat = flat.with_rect(b);
        tilted = tilted.with_rect(b);
        tilted_back = tilted_back.with_rect(b);
    }
    assert_matches_ray_cast(&flat, &cam, "flat wall");
    assert_matches_ray_cast(&tilted, &cam, "wall receding to the right");
    assert_matches_ray_cast(&tilted_back, &cam, "wall receding to the left");
    // A quarter-resolution camera (as the tracker's 160x120 images).
    let small = cam.downsample(4);
    assert_matches_ray_cast(&flat, &small, "flat wall, 160x120");
}
