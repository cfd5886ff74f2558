//! End-to-end tests of `cpf-tracker track`: a tiny simulated sequence is
//! written with `cpf-tracker simulate`, tracked, and the outputs checked;
//! bad input exits with code 2, one line, and leaves no finished-looking
//! output behind.

use std::path::{Path, PathBuf};

use sequence::Sequence;
use std::process::Output;

mod common;

use common::simulate;

/// `track` with `--quiet`.
fn track(seq: &Path, out: &Path, extra: &[&str]) -> Output {
    common::track(seq, out, &[&["--quiet"], extra].concat())
}

fn assert_fails_cleanly(o: &Output, needle: &str, out: &Path) {
    common::assert_fails_cleanly(o, &[needle], out);
}

fn seq_dir(tmp: &tempfile::TempDir) -> PathBuf {
    let d = tmp.path().join("seq");
    simulate(&d, 2, 6);
    d
}

#[test]
fn track_writes_poses_metrics_summary_and_overlays() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = seq_dir(&tmp);
    let out = tmp.path().join("out");
    let o = track(&seq, &out, &["--evals", "600", "--overlay", "--seed", "3"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let poses = std::fs::read_to_string(out.join("poses.csv")).unwrap();
    let mut lines = poses.lines();
    assert_eq!(
        lines.next(),
        Some("frame,time,object,tx,ty,tz,qx,qy,qz,qw,confidence,lost")
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 6 * 2);
    for r in &rows {
        assert_eq!(r.len(), 12);
        let q: Vec<f64> = r[6..10].iter().map(|v| v.parse().unwrap()).collect();
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() < 1e-5, "unit quaternion {q:?}");
        let tz: f64 = r[5].parse().unwrap();
        assert!((0.5..3.0).contains(&tz), "{tz}");
    }

    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let m: Vec<&str> = metrics.lines().collect();
    assert_eq!(
        m[0],
        "object,trans_rmse_mm,rot_rmse_deg,visible_trans_rmse_mm,visible_rot_rmse_deg,visible_frames,lost_share"
    );
    assert_eq!(m.len(), 1 + 2 + 1);
    assert!(m[3].starts_with("all,"));
    let all: Vec<&str> = m[3].split(',').collect();
    let all_t: f64 = all[1].parse().unwrap();
    // The simulator keeps both boxes at least half visible, so every
    // box-frame counts in the visible-only RMSE, which is then the RMSE.
    assert_eq!(all[5], "12");
    assert_eq!(all[3], all[1]);
    let lost: f64 = all[6].parse().unwrap();
    assert!((0.0..=1.0).contains(&lost));
    // 6 frames from the true initial pose: far below the 2 cm pixel size
    // at 80×60 and 1.5 m would be a loss of track.
    assert!(all_t < 30.0, "{all_t} mm");

    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let s: Vec<&str> = summary.lines().collect();
    assert_eq!(
        s[0],
        "filter,blocks,evals,particles,frames,trans_rmse_mm,rot_rmse_deg,visible_trans_rmse_mm,visible_rot_rmse_deg,lost_share,ms_per_frame,joint_rmse_deg,ee_rmse_mm"
    );
    let f: Vec<&str> = s[1].split(',').collect();
    assert_eq!(&f[..5], &["cpf", "coordinate", "600", "50", "6"]);
    assert!(f[10].parse::<f64>().unwrap() > 0.0);

    for i in 0..6 {
        let p = out.join("overlay").join(format!("{i:06}.png"));
        let img = image::open(&p).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (640, 480));
    }
    // No temporary files remain.
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(!name.ends_with(".part"), "{name}");
    }

    // Same seed, same poses (and PF with object blocks runs too).
    let out2 = tmp.path().join("out2");
    let o = track(&seq, &out2, &["--evals", "600", "--seed", "3"]);
    assert!(o.status.success());
    assert_eq!(
        std::fs::read_to_string(out2.join("poses.csv")).unwrap(),
        poses
    );
    let out3 = tmp.path().join("out3");
    let o = track(
        &seq,
        &out3,
        &["--evals", "300", "--filter", "pf", "--likelihood", "full"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = std::fs::read_to_string(out3.join("summary.csv")).unwrap();
    assert!(
        s.lines()
            .nth(1)
            .unwrap()
            .starts_with("pf,single,300,300,6,"),
        "{s}"
    );
}

#[test]
fn bad_flags_exit_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = seq_dir(&tmp);
    let out = tmp.path().join("out");
    // 2 boxes, per-coordinate blocks: 12 blocks.
    assert_fails_cleanly(&track(&seq, &out, &["--evals", "11"]), "--evals", &out);
    assert_fails_cleanly(
        &track(&seq, &out, &["--downsample", "0"]),
        "--downsample",
        &out,
    );
    assert_fails_cleanly(
        &track(
            &seq,
            &out,
            &["--renderer", "wgpu", "--likelihood", "incremental"],
        ),
        "--renderer",
        &out,
    );
    let missing = tmp.path().join("nope");
    assert_fails_cleanly(&track(&missing, &out, &[]), "nope", &out);
    for (flag, value) in [
        ("--scheme", "best"),
        ("--resample-when", "ess:2"),
        ("--resample-when", "kl:-1"),
        ("--resample-when", "sometimes"),
        ("--order", "smart"),
        ("--metrics-from", "6"),
        ("--init-iterations", "many"),
        ("--process", "brownian"),
        ("--noise-scale", "-1"),
        ("--noise-scale", "inf"),
        ("--p-occlude", "-0.1"),
        ("--p-stay-occluded", "1.2"),
    ] {
        assert_fails_cleanly(&track(&seq, &out, &[flag, value]), flag, &out);
    }
    // An occlusion chain that would oscillate names the flag that breaks it.
    assert_fails_cleanly(
        &track(&seq, &out, &["--p-occlude", "0.8"]),
        "--p-stay-occluded",
        &out,
    );
}

/// `--order`, `--scheme`, `--resample-when` and `--blocks split` reach the
/// filter: each changes the estimates, and the same flags give the same
/// poses again.
#[test]
fn filter_flags_change_the_estimates_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = seq_dir(&tmp);
    let poses = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let o = track(&seq, &out, &[&["--evals", "240"], extra].concat());
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        std::fs::read_to_string(out.join("poses.csv")).unwrap()
    };
    let fixed = poses("fixed", &[]);
    assert_eq!(fixed, poses("fixed-again", &["--order", "fixed"]));
    for (name, extra) in [
        ("random", &["--order", "random"][..]),
        ("auto", &["--order", "auto"]),
        ("multinomial", &["--scheme", "multinomial"]),
        ("kl", &["--resample-when", "kl:2"]),
        ("split", &["--blocks", "split"]),
        ("paper-process", &["--process", "paper"]),
        ("noise", &["--noise-scale", "2"]),
        (
            "occlusion",
            &["--p-occlude", "0.3", "--p-stay-occluded", "0.9"],
        ),
    ] {
        let a = poses(name, extra);
        assert_ne!(a, fixed, "{name} gave the default's poses");
        assert_eq!(a, poses(&format!("{name}-again"), extra), "{name}");
    }
    // --paper is the authors' settings spelled out, and an explicit flag
    // overrides it.
    assert_eq!(
        poses("paper", &["--paper"]),
        poses(
            "paper-spelled",
            &[
                "--process",
                "paper",
                "--scheme",
                "multinomial",
                "--resample-when",
                "kl:2",
                "--order",
                "fixed"
            ]
        )
    );
    assert_eq!(
        poses("paper-damped", &["--paper", "--process", "damped"]),
        poses(
            "authors-resampling",
            &["--scheme", "multinomial", "--resample-when", "kl:2"]
        )
    );
    // The defaults are systematic resampling at ESS < N/2.
    assert_eq!(
        fixed,
        poses(
            "defaults-spelled",
            &["--scheme", "systematic", "--resample-when", "ess:0.5"]
        )
    );
    // Never resampling is the PF whatever the order: same particles, same
    // weights up to rounding, so the same poses to the printed digits.
    let never = poses("never", &["--resample-when", "never"]);
    assert_eq!(
        never,
        poses(
            "never-random",
            &["--resample-when", "never", "--order", "random"]
        )
    );
}

#[test]
fn corrupt_frame_mid_sequence_leaves_no_finished_output() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = seq_dir(&tmp);
    let out = tmp.path().join("out");
    // A finished earlier run must not survive a failed rerun.
    let o = track(&seq, &out, &["--evals", "120"]);
    assert!(o.status.success());
    assert!(out.join("summary.csv").exists());
    let frame = seq.join("depth").join("000003.png");
    std::fs::write(&frame, b"not a png at all").unwrap();
    let o = track(&seq, &out, &["--evals", "120"]);
    assert_fails_cleanly(&o, "000003.png", &out);
    // The streamed poses' temporary file went with the failed run.
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".part"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}

/// A bad ground-truth row (a NaN, a row missing, a row cut short) ends the
/// run before anything is written: exit code 2, one line naming
/// `sequence.ron` and the row.
#[test]
fn bad_ground_truth_rows_exit_2_naming_the_file_and_row() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = seq_dir(&tmp);
    let path = seq.join("sequence.ron");
    let text = std::fs::read_to_string(&path).unwrap();
    let (head, rows) = text.split_once("ground_truth: Some([\n").unwrap();
    let mut lines: Vec<String> = rows.lines().map(str::to_string).collect();
    assert!(
        lines[2].trim_start().starts_with("[(translation: ("),
        "{}",
        lines[2]
    );
    let with = |lines: &[String]| format!("{head}ground_truth: Some([\n{}\n", lines.join("\n"));
    // Row 2's first x NaN.
    let nan = {
        let mut l = lines.clone();
        let (a, b) = l[2].split_once("[(translation: (").unwrap();
        let rest = b.split_once(", ").unwrap().1;
        l[2] = format!("{a}[(translation: (NaN, {rest}");
        l
    };
    // Row 1 with its first pose only.
    let short = {
        let mut l = lines.clone();
        let cut = l[1].find("), (").unwrap();
        l[1] = format!("{}],", &l[1][..cut + 1]);
        l
    };
    lines.remove(5);
    for (bad, needle) in [
        (with(&nan), "sequence.ron: ground_truth[2][0]"),
        (
            with(&lines),
            "sequence.ron: ground_truth: has 5 rows but there are 6 frames",
        ),
        (
            with(&short),
            "sequence.ron: ground_truth[1]: has 1 poses but there are 2 objects",
        ),
    ] {
        std::fs::write(&path, bad).unwrap();
        let out = tmp.path().join("out");
        let o = track(&seq, &out, &["--evals", "120"]);
        assert_fails_cleanly(&o, needle, &out);
    }
}

/// A reader that closes stdout before the summary line is printed
/// (`cpf-tracker track … | head -0`) ends the run with code 0 and no panic,
/// and the files are all written.
#[test]
fn a_closed_stdout_is_not_a_panic() {
    use std::process::Stdio;
    let tmp = tempfile::tempdir().unwrap();
    let seq = seq_dir(&tmp);
    let out = tmp.path().join("out");
    let mut child = common::bin()
        .arg("track")
        .arg(&seq)
        .arg("--out")
        .arg(&out)
        .args(["--evals", "120"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end now: the summary line meets a broken pipe.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(o.status.success(), "{:?}: {err}", o.status);
    assert!(out.join("summary.csv").exists());
}

/// Rough initial poses (5 cm, 25° off, written by `simulate --init-error`)
/// converge with `--init-iterations`: after frame 20 the error is close to
/// the exactly initialised run's, and lower than without the iterations.
/// The same flags give the same poses.
#[test]
fn rough_initial_poses_converge_with_init_iterations() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let o = common::bin()
            .arg("simulate")
            .args([
                "--boxes", "2", "--frames", "40", "--width", "320", "--height", "240",
            ])
            .args(["--seed", "0", "--quiet"])
            .args(extra)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let exact = sim("exact", &[]);
    let rough = sim("rough", &["--init-error", "0.05,25"]);
    // The initial poses really are off, the ground truth is not.
    let (e, r) = (
        Sequence::load(&exact).unwrap(),
        Sequence::load(&rough).unwrap(),
    );
    assert_eq!(e.ground_truth(), r.ground_truth());
    for (a, b) in e.initial_poses().iter().zip(r.initial_poses()) {
        let d = (a.translation.vector - b.translation.vector).norm();
        assert!((d - 0.05).abs() < 1e-9, "{d}");
        assert!((a.rotation.angle_to(&b.rotation).to_degrees() - 25.0).abs() < 1e-6);
    }
    let run = |seq: &Path, name: &str, iterations: &str| {
        let out = tmp.path().join(name);
        let o = track(
            seq,
            &out,
            &[
                "--downsample",
                "4",
                "--evals",
                "600",
                "--metrics-from",
                "20",
                "--init-iterations",
                iterations,
            ],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s = std::fs::read_to_string(out.join("summary.csv")).unwrap();
        let f: Vec<f64> = s
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .skip(5)
            .take(2)
            .map(|v| v.parse().unwrap())
            .collect();
        (
            f[0],
            f[1],
            std::fs::read_to_string(out.join("poses.csv")).unwrap(),
        )
    };
    let (et, er, _) = run(&exact, "e", "0");
    let (rt, rr, _) = run(&rough, "r", "0");
    let (at, ar, poses) = run(&rough, "a", "10");
    assert!(
        at <= 1.5 * et && ar <= 1.5 * er,
        "annealed {at} mm {ar}° vs exact {et} mm {er}°"
    );
    assert!(
        at < rt && ar < rr,
        "annealed {at} mm {ar}° vs rough {rt} mm {rr}°"
    );
    assert_eq!(run(&rough, "a2", "10").2, poses);
}
