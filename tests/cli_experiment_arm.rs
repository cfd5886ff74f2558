//! `cpf-tracker experiment arm` at a tiny scale: the schema of every
//! output, determinism of the accuracy columns, resuming (finished cells are
//! not recomputed) and a changed parameter refused without --force.

use std::path::Path;
use std::process::Output;

mod common;

use common::{ok, read, without_last_column};

fn arm(args: &[&str], out: &Path) -> Output {
    common::experiment("arm", args, out)
}

const TINY: [&str; 8] = [
    "--runs",
    "2",
    "--frames",
    "3",
    "--evals",
    "300",
    "--no-kinect",
    "-q",
];

#[test]
fn tiny_arm_experiment_writes_its_outputs_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("arm");
    ok(&arm(&TINY, &out));
    let summary = read(&out.join("summary.csv"));
    let lines: Vec<&str> = summary.lines().collect();
    assert_eq!(
        lines[0],
        "filter,blocks,run,joint_rmse_deg,ee_rmse_mm,ms_per_frame"
    );
    assert_eq!(lines.len(), 1 + 3 * 2);
    assert!(lines[1].starts_with("pf,single,0,"));
    assert!(lines[3].starts_with("cpf,coordinate,0,"));
    assert!(lines[5].starts_with("cpf-limb,limb,0,"));
    for l in &lines[1..] {
        let f: Vec<f64> = l.split(',').skip(3).map(|v| v.parse().unwrap()).collect();
        assert!(f.iter().all(|v| v.is_finite() && *v >= 0.0), "{l}");
    }
    let md = read(&out.join("summary.md"));
    assert!(md.contains("| cpf-limb | limb |"), "{md}");
    for png in ["joint_rmse_over_time.png", "per_joint.png"] {
        assert!(out.join(png).exists(), "{png}");
    }

    // Resume: every cell is there, nothing is recomputed (same files).
    let cell = out.join("cells").join("cpf-run1.csv");
    let before = read(&cell);
    std::fs::remove_file(out.join("summary.csv")).unwrap();
    ok(&arm(&TINY, &out));
    assert_eq!(read(&cell), before);
    assert_eq!(read(&out.join("summary.csv")), summary);

    // Same parameters in a new directory: same accuracy (timing aside).
    let out2 = tmp.path().join("arm2");
    ok(&arm(&TINY, &out2));
    assert_eq!(
        without_last_column(&read(&out2.join("summary.csv")), ','),
        without_last_column(&summary, ',')
    );

    // Other parameters without --force: refused, naming the field.
    let mut other = TINY.to_vec();
    other[3] = "4";
    let o = arm(&other, &out);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("frames"), "{err}");
    ok(&arm(&[other.as_slice(), &["--force"]].concat(), &out));

    // The joints' process noise is a parameter of the store too.
    let wide = [other.as_slice(), &["--joint-sigma", "0.4"]].concat();
    let o = arm(&wide, &out);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("joint-sigma"), "{err}");
    let o = arm(
        &[TINY.as_slice(), &["--joint-sigma", "-1"]].concat(),
        &tmp.path().join("bad"),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--joint-sigma"));
}

#[test]
fn another_robot_and_motion_law() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("coupled");
    let robot =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/two_arm_coupled.ron");
    let args = [
        "--runs",
        "1",
        "--frames",
        "3",
        "--evals",
        "300",
        "--no-kinect",
        "-q",
        "--filters",
        "cpf",
        "--motion",
        "point-to-point",
        "--robot",
    ];
    let mut all: Vec<&str> = args.to_vec();
    let r = robot.to_str().unwrap();
    all.push(r);
    ok(&arm(&all, &out));
    let md = read(&out.join("summary.md"));
    assert!(md.starts_with("Robot two_arm_coupled, 22 joints"), "{md}");
    assert!(md.contains("point-to-point"), "{md}");
    let cell = read(&out.join("cells").join("cpf-run0.csv"));
    assert_eq!(cell.lines().filter(|l| l.starts_with("joint,")).count(), 22);
    let params = read(&out.join("params.ron"));
    assert!(params.contains("point-to-point"), "{params}");

    // A robot file that cannot be read: one line naming it, nothing written.
    let bad = tmp.path().join("bad");
    let mut b: Vec<&str> = args.to_vec();
    b.push("/no/such/robot.ron");
    let o = arm(&b, &bad);
    common::assert_one_error_line(&o, &["/no/such/robot.ron"]);
    assert!(!bad.join("params.ron").exists());
}

#[test]
fn shards_then_merge_and_a_merge_with_cells_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("arm");
    let args = [
        "--runs",
        "1",
        "--frames",
        "3",
        "--evals",
        "300",
        "--no-kinect",
        "-q",
        "--filters",
        "pf,cpf-limb",
    ];
    let with = |extra: &[&'static str]| [args.as_slice(), extra].concat();
    // Shard 1/2 owns cell 0 (pf, run 0): no summary.
    ok(&arm(&with(&["--shard", "1/2"]), &out));
    assert!(out.join("cells").join("pf-run0.csv").is_file());
    assert!(!out.join("cells").join("cpf-limb-run0.csv").exists());
    assert!(!out.join("summary.csv").exists());
    // A merge with the other shard's cell missing: one line naming the
    // flag, the count and the first missing cell; nothing written.
    let o = arm(&with(&["--merge"]), &out);
    common::assert_fails_cleanly(
        &o,
        &["--merge: 1 of 2 cells are missing", "cpf-limb-run0.csv"],
        &out,
    );
    ok(&arm(&with(&["--shard", "2/2"]), &out));
    ok(&arm(&with(&["--merge"]), &out));
    let summary = read(&out.join("summary.csv"));
    assert_eq!(summary.lines().count(), 3, "{summary}");
    // The merged summary is the one-process run's (timing aside).
    let one = tmp.path().join("one");
    ok(&arm(&args, &one));
    assert_eq!(
        without_last_column(&read(&one.join("summary.csv")), ','),
        without_last_column(&summary, ',')
    );
}
