//! Tracking with the wgpu likelihood (`--renderer wgpu`): a short simulated
//! sequence tracked with wgpu gives a track close to the CPU full
//! likelihood's, the CLI runs it end to end, and its flag combinations and
//! a missing adapter fail with one line.
//!
//! The tests that render run on whatever adapter wgpu finds
//! (`WGPU_BACKEND=gl|vulkan` selects Mesa's llvmpipe or lavapipe). With
//! `CPF_REQUIRE_WGPU=1` (CI) a missing adapter fails them; otherwise they
//! print a loud message and skip.

use std::path::Path;

use scene_sim::{SimConfig, simulate_in_memory};
use tracker::track::{ScoringKind, TrackConfig, TrackResult, track_sequence};

/// Whether a wgpu adapter exists; panics if none and `CPF_REQUIRE_WGPU` is set.
fn have_wgpu() -> bool {
    let require = std::env::var("CPF_REQUIRE_WGPU").is_ok_and(|v| !v.is_empty() && v != "0");
    match depth_render::WgpuRenderer::new() {
        Ok(_) => true,
        Err(e) if require => {
            panic!("CPF_REQUIRE_WGPU is set but the wgpu backend is unavailable: {e}")
        }
        Err(e) => {
            eprintln!(
                "\n!!!!!!!! SKIPPING wgpu test: no wgpu adapter ({e}). Set CPF_REQUIRE_WGPU=1 to make this fail. !!!!!!!!\n"
            );
            false
        }
    }
}

mod common;

use common::{assert_fails_cleanly as assert_fails_with, bin, track};

fn simulate(dir: &Path) {
    common::simulate(dir, 2, 4);
}

/// Translation (mm) and rotation (°) RMSE over all frames and objects.
fn rmse(r: &TrackResult) -> (f64, f64) {
    let m = &r.metrics.as_ref().expect("ground truth").all;
    (m.trans_rmse_m * 1e3, m.rot_rmse_rad.to_degrees())
}

/// Where the bounds come from: the two likelihoods differ only through
/// the renderers' depths (f32 interpolation differences of ≤ 1e-4 relative
/// at a few per cent of the covered pixels, and rare edge pixels), which
/// moves a particle's log-likelihood by a few 1e-4 relative (the unit test
/// in `tracker::batch` measures 3–4e-4 on lavapipe and llvmpipe): enough to
/// change some resampling draws, so the two runs are two samples of one
/// filter, not one trajectory. Both
/// must hold the track (ideal depth: 8 mm / 4°, the bound of
/// `crates/tracker/tests/tracking_accuracy.rs` and its reasoning), so per frame they can be at
/// most about twice that apart; a wrong GPU likelihood loses the boxes
/// (several cm within a few frames).
#[test]
fn wgpu_track_is_close_to_the_cpu_full_track() {
    if !have_wgpu() {
        return;
    }
    let sim = SimConfig {
        boxes: 2,
        frames: 6,
        seed: 5,
        kinect: None,
        ..SimConfig::default()
    };
    let seq = simulate_in_memory(&sim, &|_, _| {}).expect("simulate");
    let cpu = TrackConfig {
        evals: 600,
        scoring: ScoringKind::Full,
        ..TrackConfig::default()
    };
    let gpu = TrackConfig {
        scoring: ScoringKind::Wgpu,
        ..cpu
    };
    let a = track_sequence(&seq, &cpu, &mut |_, _| {}).expect("cpu track");
    let b = track_sequence(&seq, &gpu, &mut |_, _| {}).expect("wgpu track");
    eprintln!("wgpu track on: {}", b.renderer);
    assert!(b.renderer.contains("wgpu"), "{}", b.renderer);
    let (ta, ra) = rmse(&a);
    let (tb, rb) = rmse(&b);
    eprintln!(
        "cpu full: {ta:.2} mm {ra:.2}° ({:.1} ms/frame); wgpu: {tb:.2} mm {rb:.2}° ({:.1} ms/frame)",
        a.ms_per_frame(),
        b.ms_per_frame()
    );
    assert!(ta < 8.0 && ra < 4.0, "cpu full: {ta} mm {ra}°");
    assert!(tb < 8.0 && rb < 4.0, "wgpu: {tb} mm {rb}°");
    let mut worst = (0.0f64, 0.0f64);
    for (pa, pb) in a.poses.iter().flatten().zip(b.poses.iter().flatten()) {
        let dt = (pa.translation.vector - pb.translation.vector).norm() * 1e3;
        let dr = pa.rotation.angle_to(&pb.rotation).to_degrees();
        worst = (worst.0.max(dt), worst.1.max(dr));
    }
    eprintln!(
        "largest per-frame difference: {:.2} mm, {:.2}°",
        worst.0, worst.1
    );
    assert!(worst.0 < 16.0 && worst.1 < 8.0, "{worst:?}");
}

#[test]
fn cli_tracks_with_wgpu_and_full_likelihood() {
    if !have_wgpu() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let seq = tmp.path().join("seq");
    simulate(&seq);
    let out = tmp.path().join("out");
    let o = track(&seq, &out, &["--renderer", "wgpu", "--evals", "240"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line = String::from_utf8_lossy(&o.stdout);
    assert!(
        line.contains("full likelihood") && line.contains("wgpu"),
        "{line}"
    );
    let s = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let f: Vec<&str> = s.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(&f[..5], &["cpf", "coordinate", "240", "20", "4"]);
    let all_t: f64 = f[5].parse().unwrap();
    assert!(all_t < 30.0, "{all_t} mm");
    let poses = std::fs::read_to_string(out.join("poses.csv")).unwrap();
    assert_eq!(poses.lines().count(), 1 + 4 * 2);
    // An explicit --likelihood full is the same run.
    let out2 = tmp.path().join("out2");
    let o = track(
        &seq,
        &out2,
        &[
            "--renderer",
            "wgpu",
            "--evals",
            "240",
            "--likelihood",
            "full",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(out2.join("poses.csv")).unwrap(),
        poses
    );
}

#[test]
fn wgpu_with_incremental_or_without_an_adapter_fails_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = tmp.path().join("seq");
    simulate(&seq);
    let out = tmp.path().join("out");
    let o = track(
        &seq,
        &out,
        &["--renderer", "wgpu", "--likelihood", "incremental"],
    );
    assert_fails_with(&o, &["--renderer wgpu", "--likelihood incremental"], &out);
    // No adapter: Vulkan only, with a driver list that names no file.
    let o = bin()
        .arg("track")
        .arg(&seq)
        .arg("--out")
        .arg(&out)
        .args(["--renderer", "wgpu", "--quiet"])
        .env("WGPU_BACKEND", "vulkan")
        .env("VK_DRIVER_FILES", tmp.path().join("no-such-icd.json"))
        .env("VK_ICD_FILENAMES", tmp.path().join("no-such-icd.json"))
        .output()
        .expect("run track");
    assert_fails_with(&o, &["--renderer", "no wgpu adapter"], &out);
}
