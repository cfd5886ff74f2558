//! `cpf-tracker experiment block-order` end to end on a tiny grid: the
//! outputs and their schema, runs paired across orders (the fixed order's
//! runs are the box experiment's own cells), resuming, and bad flags.

mod common;

use std::path::Path;
use std::process::Output;

use common::ok;

const HEADER: &str = "order,filter,seed,run,trans_rmse_mm,rot_rmse_deg,ms_per_frame";

const TINY: &[&str] = &[
    "--boxes",
    "2",
    "--seeds",
    "0,1",
    "--runs",
    "2",
    "--frames",
    "4",
    "--evals",
    "120",
    "--downsample",
    "16",
    "--filters",
    "cpf,cpf-split",
    "--orders",
    "fixed,random,auto,model",
    "--quiet",
];

fn study(args: &[&str], out: &Path) -> Output {
    common::experiment("block-order", args, out)
}

/// `summary.csv` rows without the machine-dependent last column.
fn rows(out: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(HEADER));
    lines
        .map(|l| {
            let mut f: Vec<String> = l.split(',').map(String::from).collect();
            f.pop();
            f
        })
        .collect()
}

#[test]
fn study_runs_pairs_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("study");
    let stdout = ok(&study(TINY, &out));
    assert!(stdout.contains("block-order study: 32 runs"), "{stdout}");
    for name in ["summary.csv", "summary.md", "block_order.png"] {
        assert!(out.join(name).is_file(), "{name}");
    }
    let r = rows(&out);
    assert_eq!(r.len(), 2 * 4 * 2 * 2);
    // The fixed order's rows are exactly `experiment boxes` with the same
    // flags (same sequence, same tracking seeds).
    let boxes_out = tmp.path().join("boxes");
    ok(&common::bin()
        .args([
            "experiment",
            "boxes",
            "--boxes",
            "2",
            "--seed",
            "1",
            "--runs",
            "2",
        ])
        .args(["--frames", "4", "--evals", "120", "--downsample", "16"])
        .args(["--filters", "cpf,cpf-split", "--quiet", "--out"])
        .arg(&boxes_out)
        .output()
        .unwrap());
    let boxes_csv = std::fs::read_to_string(boxes_out.join("summary.csv")).unwrap();
    for line in boxes_csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (filter, run, t, a) = (f[2], f[4], f[5], f[6]);
        let want = vec!["fixed", filter, "1", run, t, a];
        assert!(
            r.iter().any(|row| *row == want),
            "{want:?} not in the study's rows"
        );
    }
    // Every order changes the results of at least one run (the comparison
    // can fail), and the paired table is there.
    for order in ["random", "auto", "model"] {
        let differs = r.iter().filter(|x| x[0] == order).any(|x| {
            !r.iter()
                .any(|y| y[0] == "fixed" && y[1..4] == x[1..4] && y[4..] == x[4..])
        });
        assert!(differs, "{order} gave the fixed order's results");
    }
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("| cpf | fixed | 4 |") && md.contains("/4 |"),
        "{md}"
    );
    // A rerun resumes: same rows, nothing tracked again.
    let before = std::fs::metadata(out.join("seed0-auto/cells"))
        .unwrap()
        .modified()
        .unwrap();
    ok(&study(TINY, &out));
    assert_eq!(rows(&out), r);
    let after = std::fs::metadata(out.join("seed0-auto/cells"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after);
}

#[test]
fn bad_flags_exit_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    for (args, needle) in [
        (&["--seeds", "1,1"][..], "--seeds"),
        (&["--orders", "fixed,best"], "--orders"),
        (&["--orders", "auto,auto"], "--orders"),
        (&["--filters", "cpf,kalman"], "--filters"),
        (&["--runs", "0"], "--runs"),
        (&["--evals", "10"], "--evals"),
        (&["--resample-when", "ess:3"], "--resample-when"),
    ] {
        let o = study(args, &out);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!out.join("summary.csv").exists());
    }
}
