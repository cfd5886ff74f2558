//! `cpf-tracker simulate` end to end: it writes a loadable sequence with
//! ground truth that respects the motion limits and never interpenetrates,
//! the same seed gives identical files, and bad flags exit 2 with one line.

use std::path::Path;
use std::process::{Command, Output};

use depth_render::{NO_SURFACE, Shape};
use nalgebra::Vector3;
use parry3d::query::intersection_test;
use parry3d::shape::Cuboid;
use scene_sim::{SimConfig, simulate_in_memory};
use sequence::Sequence;

fn simulate(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cpf-tracker"))
        .arg("simulate")
        .args(args)
        .output()
        .expect("run cpf-tracker")
}

/// Every file under `dir`, relative path → bytes, sorted.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

fn cuboid(shape: &Shape) -> Cuboid {
    Cuboid::new(shape.half_extents().cast::<f32>())
}

#[test]
fn tiny_simulation_writes_a_loadable_sequence() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("seq");
    let o = simulate(&[
        "--boxes",
        "2",
        "--frames",
        "3",
        "--width",
        "160",
        "--height",
        "120",
        "--seed",
        "5",
        "--table",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let seq = Sequence::load(&out).unwrap();
    assert_eq!(seq.objects().len(), 2);
    assert_eq!(seq.frame_count(), 3);
    assert_eq!((seq.camera().width, seq.camera().height), (160, 120));
    assert!((seq.times()[1] - 1.0 / 30.0).abs() < 1e-12);
    let gt = seq.ground_truth().expect("ground truth");
    assert_eq!(gt.len(), 3);
    for f in 0..3 {
        let d = seq.load_frame(f).unwrap();
        let seen = d.iter().filter(|&&z| z != NO_SURFACE).count();
        // The wall fills the background: most pixels have a reading, and
        // some don't (Kinect shadows and edge dropout).
        assert!(
            seen > d.len() / 2 && seen < d.len(),
            "frame {f}: {seen} of {}",
            d.len()
        );
        assert!(
            d.iter()
                .filter(|z| z.is_finite())
                .all(|&z| (0.5..=6.0).contains(&z))
        );
    }
    // The boxes are where the ground truth says: the depth at a box centre's
    // pixel is in front of the wall (3 m), unless the other box hides it.
    let cam = seq.camera();
    let d0 = seq.load_frame(0).unwrap();
    let mut in_front = 0;
    for pose in &gt[0] {
        let c = cam.project(&nalgebra::Point3::from(pose.translation.vector));
        let (col, row) = (c.x.round() as usize, c.y.round() as usize);
        let z = d0[row * cam.width as usize + col];
        in_front += usize::from(z < 2.8);
    }
    assert!(in_front >= 1);
}

#[test]
fn same_seed_same_files_other_seed_other_files() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: &str| {
        let out = tmp.path().join(name);
        let o = simulate(&[
            "--boxes",
            "3",
            "--frames",
            "4",
            "--width",
            "160",
            "--height",
            "120",
            "--seed",
            seed,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(o.stderr.is_empty(), "--quiet prints nothing");
        files(&out)
    };
    let a = run("a", "11");
    let b = run("b", "11");
    assert_eq!(a.len(), 6); // sequence.ron, stats.ron and 4 PNGs
    assert!(a == b, "same seed must give identical files");
    let c = run("c", "12");
    assert!(a != c);
}

#[test]
fn written_motion_respects_limits_and_never_interpenetrates() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("seq");
    let o = simulate(&[
        "--boxes",
        "5",
        "--frames",
        "90",
        "--width",
        "64",
        "--height",
        "48",
        "--no-kinect",
        "--table",
        "--seed",
        "3",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let seq = Sequence::load(&out).unwrap();
    let gt = seq.ground_truth().unwrap();
    let shapes: Vec<Shape> = seq.objects().iter().map(|o| o.shape).collect();
    for s in &shapes {
        let Shape::Box { size } = s;
        assert!(size.iter().all(|e| (0.06..=0.25).contains(e)), "{size:?}");
        assert!(
            (size[0] - size[1]).abs() > 0.01
                && (size[1] - size[2]).abs() > 0.01
                && (size[0] - size[2]).abs() > 0.01
        );
    }
    let mut path = vec![0.0; shapes.len()];
    for f in 0..seq.frame_count() {
        for i in 0..shapes.len() {
            let p = gt[f][i];
            assert!(
                (0.8..=2.5).contains(&p.translation.z),
                "frame {f} box {i} at z {}",
                p.translation.z
            );
            for j in i + 1..shapes.len() {
                let hit = intersection_test(
                    &p.cast::<f32>(),
                    &cuboid(&shapes[i]),
                    &gt[f][j].cast::<f32>(),
                    &cuboid(&shapes[j]),
                )
                .unwrap();
                assert!(!hit, "frame {f}: boxes {i} and {j} interpenetrate");
            }
            if f > 0 {
                let dt = seq.times()[f] - seq.times()[f - 1];
                let q = gt[f - 1][i];
                // Poses pass through decimal text: allow its rounding.
                let v = (p.translation.vector - q.translation.vector).norm() / dt;
                let w = q.rotation.angle_to(&p.rotation) / dt;
                assert!(v <= 0.3 + 1e-6, "frame {f} box {i}: {v} m/s");
                assert!(
                    w <= 90f64.to_radians() + 1e-5,
                    "frame {f} box {i}: {} deg/s",
                    w.to_degrees()
                );
                path[i] += v * dt;
            }
        }
    }
    // They really move: every box covers some distance in 3 s.
    assert!(path.iter().all(|&l| l > 0.02), "{path:?}");
    // The wall is behind every box.
    let wall = Cuboid::new(Vector3::new(10.0f32, 10.0, 0.1));
    let wall_pose = nalgebra::Isometry3::<f32>::translation(0.0, 0.0, 3.1);
    for row in gt {
        for (pose, s) in row.iter().zip(&shapes) {
            assert!(
                !intersection_test(&pose.cast::<f32>(), &cuboid(s), &wall_pose, &wall).unwrap()
            );
        }
    }
}

#[test]
fn library_in_memory_equals_the_cli_output() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("seq");
    let o = simulate(&[
        "--boxes",
        "2",
        "--frames",
        "2",
        "--width",
        "160",
        "--height",
        "120",
        "--seed",
        "9",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let disk = Sequence::load(&out).unwrap();
    let cfg = SimConfig {
        boxes: 2,
        frames: 2,
        seed: 9,
        camera: *disk.camera(),
        ..SimConfig::default()
    };
    let mem = simulate_in_memory(&cfg, &|_, _| {}).unwrap();
    for f in 0..2 {
        assert!(
            mem.load_frame(f).unwrap() == disk.load_frame(f).unwrap(),
            "frame {f}"
        );
    }
    assert_eq!(mem.objects(), disk.objects());
}

fn assert_fails(args: &[&str], want: &str) {
    let o = simulate(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(want), "{args:?}: got {err:?}, want {want:?}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err:?}");
    assert!(
        err.starts_with("error: ") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn bad_flags_exit_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let o = out.to_str().unwrap();
    assert_fails(&["--boxes", "0", "--frames", "3", "--out", o], "--boxes");
    assert_fails(&["--boxes", "2", "--frames", "0", "--out", o], "--frames");
    assert_fails(&["--frames", "2", "--fps", "0", "--out", o], "--fps");
    assert_fails(&["--frames", "2", "--width", "0", "--out", o], "--width");
    assert_fails(
        &["--frames", "2", "--depth-scale", "NaN", "--out", o],
        "--depth-scale",
    );
    assert_fails(
        &["--frames", "2", "--max-speed=-1", "--out", o],
        "--max-speed",
    );
    assert_fails(
        &[
            "--boxes", "400", "--frames", "1", "--width", "64", "--height", "48", "--out", o,
        ],
        "--boxes: cannot place 400 boxes",
    );
    assert_fails(
        &["--frames", "2", "--scenario", "busy", "--out", o],
        "--scenario",
    );
    for bad in ["0.05", "x,1", "-1,5", "0.05,200", "NaN,3"] {
        assert_fails(
            &["--frames", "2", "--init-error", bad, "--out", o],
            "--init-error",
        );
    }
    assert_fails(
        &[
            "--boxes",
            "13",
            "--frames",
            "2",
            "--scenario",
            "hidden",
            "--out",
            o,
        ],
        "--boxes",
    );
    // An output path under a regular file cannot be created.
    let file = tmp.path().join("plain");
    std::fs::write(&file, b"x").unwrap();
    let under = file.join("seq");
    assert_fails(
        &[
            "--boxes",
            "1",
            "--frames",
            "1",
            "--width",
            "64",
            "--height",
            "48",
            "--out",
            under.to_str().unwrap(),
        ],
        "plain",
    );
    let missing = tmp.path().join("none.ron");
    assert_fails(
        &[
            "--frames",
            "1",
            "--kinect-config",
            missing.to_str().unwrap(),
            "--out",
            o,
        ],
        "none.ron",
    );
    // Nothing that looks like a finished sequence was left behind.
    assert!(!out.join("sequence.ron").exists());
}

/// Visible fractions measured independently of the simulator's own check,
/// with `depth-render` alone and at the full resolution of `cam`: per box,
/// pixels of the image where it is the nearest surface, over the pixels of
/// its whole silhouette on a canvas padded by half an image on every side
/// (so the part outside the image counts as hidden; inside the working
/// volume no silhouette reaches that far out).
fn full_resolution_fractions(
    cam: &depth_render::Camera,
    shapes: &[Shape],
    poses: &[nalgebra::Isometry3<f64>],
    statics: &[(Shape, nalgebra::Isometry3<f64>)],
) -> Vec<f64> {
    use depth_render::{Camera, PixelRect, Rasterizer};
    let (px, py) = (cam.width / 2, cam.height / 2);
    let canvas = Camera {
        width: cam.width + 2 * px,
        height: cam.height + 2 * py,
        cx: cam.cx + px as f64,
        cy: cam.cy + py as f64,
        ..*cam
    };
    let r = Rasterizer::new(&canvas).unwrap();
    let image = PixelRect::new(px, py, px + cam.width - 1, py + cam.height - 1).unwrap();
    let all_shapes: Vec<Shape> = shapes
        .iter()
        .copied()
        .chain(statics.iter().map(|s| s.0))
        .collect();
    let all_poses: Vec<_> = poses
        .iter()
        .copied()
        .chain(statics.iter().map(|s| s.1))
        .collect();
    let mut scene = vec![NO_SURFACE; canvas.pixel_count()];
    r.render_rect(&all_shapes, &all_poses, image, &mut scene)
        .unwrap();
    let mut alone = vec![NO_SURFACE; canvas.pixel_count()];
    let w = canvas.width as usize;
    shapes
        .iter()
        .zip(poses)
        .map(|(s, p)| {
            let Some(rect) = r.footprint(s, p) else {
                return 0.0;
            };
            // The silhouette must not be clipped by the padded canvas.
            assert!(
                rect.x0 > 0
                    && rect.y0 > 0
                    && rect.x1 < canvas.width - 1
                    && rect.y1 < canvas.height - 1,
                "silhouette reaches the canvas border: {rect:?}"
            );
            r.render_rect(&[*s], &[*p], rect, &mut alone).unwrap();
            let (mut own, mut seen) = (0usize, 0usize);
            for row in rect.y0..=rect.y1 {
                for col in rect.x0..=rect.x1 {
                    let k = row as usize * w + col as usize;
                    if alone[k].is_finite() {
                        own += 1;
                        let inside = (image.y0..=image.y1).contains(&row)
                            && (image.x0..=image.x1).contains(&col);
                        seen += usize::from(inside && alone[k] <= scene[k]);
                    }
                }
            }
            assert!(own > 0, "every box covers pixels at full resolution");
            seen as f64 / own as f64
        })
        .collect()
}

/// Tolerance between the simulator's check (at a quarter of 640×480,
/// 160×120) and this full-resolution measurement. A visible fraction is a
/// ratio of two pixel counts of regions bounded by a few straight edges;
/// sampled at a 4× coarser pitch each count can be off by about half a
/// coarse pixel along every boundary, which for the smallest silhouettes
/// (6 cm edges at 2.5 m, ≈ 3.5 coarse pixels across) is several per cent of
/// the area. Measured over seeds 0–7 × {3, 6, 12} boxes × 300 frames (table
/// on odd seeds): the two measurements of any box in any frame differed by
/// at most 0.051, and no box fell below 0.486 at full resolution with
/// `min_visible = 0.5`. 0.06 covers that with a little room.
const QUARTER_RESOLUTION_TOLERANCE: f64 = 0.06;

#[test]
fn every_box_stays_at_least_min_visible_in_every_frame() {
    use scene_sim::simulate_motion;
    let mut worst = f64::INFINITY;
    for (boxes, seed) in [(3, 0), (6, 0), (12, 0), (6, 1)] {
        let cfg = SimConfig {
            boxes,
            frames: 90,
            seed,
            ..SimConfig::default()
        };
        assert_eq!(cfg.min_visible, 0.5, "the documented default");
        let m = simulate_motion(&cfg).unwrap();
        let statics: Vec<_> = m.statics.iter().map(|s| (s.shape, s.pose)).collect();
        for (f, row) in m.poses.iter().enumerate() {
            let vis = full_resolution_fractions(&cfg.camera, &m.shapes, row, &statics);
            for (i, v) in vis.iter().enumerate() {
                worst = worst.min(*v);
                assert!(
                    *v >= cfg.min_visible - QUARTER_RESOLUTION_TOLERANCE,
                    "{boxes} boxes, seed {seed}, frame {f}: box {i} only {v:.3} visible"
                );
            }
        }
        // The constraint does not freeze the scene: most steps are taken.
        let s = m.stats;
        assert!(s.held * 10 < (boxes * 89) as u64, "{s:?}");
        eprintln!("{boxes} boxes, seed {seed}: {s:?}");
    }
    eprintln!("least visible fraction at full resolution: {worst:.3}");
    // Boxes still occlude each other: partial occlusion, not none.
    assert!(worst < 0.9, "{worst}");
}

#[test]
fn without_the_constraint_boxes_do_get_hidden() {
    // The check is what keeps boxes visible: with --min-visible 0 the same
    // scene hides some box far more (this is the sequence the box
    // experiment found unusable).
    use scene_sim::simulate_motion;
    let cfg = SimConfig {
        boxes: 6,
        frames: 90,
        min_visible: 0.0,
        ..SimConfig::default()
    };
    let m = simulate_motion(&cfg).unwrap();
    let statics: Vec<_> = m.statics.iter().map(|s| (s.shape, s.pose)).collect();
    let worst = m
        .poses
        .iter()
        .flat_map(|row| full_resolution_fractions(&cfg.camera, &m.shapes, row, &statics))
        .fold(f64::INFINITY, f64::min);
    assert!(worst < 0.3, "{worst}");
}

#[test]
fn bad_min_visible_exits_2_naming_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let o = tmp.path().join("x");
    let o = o.to_str().unwrap();
    for bad in [
        "--min-visible=1.5",
        "--min-visible=-0.1",
        "--min-visible=NaN",
    ] {
        assert_fails(&["--frames", "2", bad, "--out", o], "--min-visible");
    }
}

/// Every scenario writes `stats.ron`, which says which scenario it is and
/// what the boxes did; the crowded one hides boxes, the default does not.
#[test]
fn scenarios_record_their_statistics() {
    let tmp = tempfile::tempdir().unwrap();
    let stats = |scenario: &str| {
        let out = tmp.path().join(scenario);
        let o = simulate(&[
            "--boxes",
            "6",
            "--frames",
            "40",
            "--width",
            "160",
            "--height",
            "120",
            "--scenario",
            scenario,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        Sequence::load(&out).unwrap();
        let text = std::fs::read_to_string(out.join(scene_sim::STATS_FILE)).unwrap();
        ron::from_str::<scene_sim::SequenceStats>(&text).unwrap()
    };
    let d = stats("default");
    assert_eq!(d.scenario, scene_sim::Scenario::Default);
    assert_eq!(d.boxes.len(), 6);
    assert_eq!(d.share_below_30, 0.0);
    let c = stats("crowded");
    assert_eq!(c.scenario, scene_sim::Scenario::Crowded);
    assert!(c.share_below_30 > 0.0, "{c:?}");
    let f = stats("fast");
    assert!(f.speed_mps.max > d.speed_mps.max, "{f:?}");
    let h = stats("hidden");
    assert!(h.boxes.iter().any(|b| b.frames_hidden > 0), "{h:?}");
}

/// With stderr closed (a reader that has gone away), the closing
/// "wrote …" lines are dropped: the run still succeeds and its sequence
/// loads (an `eprintln!` would panic, exit 101).
#[test]
fn a_closed_stderr_is_not_a_panic() {
    use std::process::Stdio;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("seq");
    let mut child = Command::new(env!("CARGO_BIN_EXE_cpf-tracker"))
        .arg("simulate")
        .args([
            "--boxes", "1", "--frames", "3", "--width", "80", "--height", "60",
        ])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end now: the summary lines meet a broken pipe.
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    assert_eq!(Sequence::load(&out).unwrap().frame_count(), 3);
}
