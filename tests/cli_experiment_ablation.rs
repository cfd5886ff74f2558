//! `cpf-tracker experiment ablation` end to end on a tiny study: the
//! outputs and their schema, that the variants share one sequence per
//! scenario, that the base row equals a plain box experiment with the same
//! settings, resuming, and bad flags exiting 2 with one line naming the flag.

mod common;

use std::path::Path;
use std::process::Output;

use common::{ok, read, without_last_column};

const HEADER: &str = "scenario,variant,filter,run,trans_rmse_mm,rot_rmse_deg,visible_trans_rmse_mm,visible_rot_rmse_deg,lost_share,ms_per_frame";

/// 1 box, 2 scenarios × 2 variants × 1 run of 4 frames at 40×30.
const TINY: &[&str] = &[
    "--boxes",
    "1",
    "--runs",
    "1",
    "--frames",
    "4",
    "--evals",
    "60",
    "--downsample",
    "16",
    "--seed",
    "3",
    "--scenarios",
    "default,fast",
    "--variants",
    "base",
    "process=paper+noise-scale=2",
    "--quiet",
];

fn ablation(args: &[&str], out: &Path) -> Output {
    common::experiment("ablation", args, out)
}

#[test]
fn tiny_study_writes_its_outputs_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a");
    let stdout = ok(&ablation(TINY, &out));
    assert!(stdout.contains("ablation: 4 runs"), "{stdout}");
    let csv = read(&out.join("summary.csv"));
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(HEADER));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let keys: Vec<(&str, &str)> = rows.iter().map(|r| (r[0], r[1])).collect();
    assert_eq!(
        keys,
        [
            ("default", "base"),
            ("default", "process=paper+noise-scale=2"),
            ("fast", "base"),
            ("fast", "process=paper+noise-scale=2")
        ]
    );
    // The variant changes the estimates; the scene is shared by both.
    assert_ne!(rows[0][4..9], rows[1][4..9]);
    let seqs: Vec<_> = std::fs::read_dir(out.join("sequences"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(seqs.len(), 2, "{seqs:?}");
    assert!(out.join("default/base/params.ron").is_file());
    assert!(!out.join("default/base/sequences").exists());
    let md = read(&out.join("summary.md"));
    assert!(
        md.contains("### fast") && md.contains("| base | cpf |"),
        "{md}"
    );
    assert!(out.join("ablation.png").is_file());

    // The base variant is the plain box experiment with the same settings.
    let boxes_out = dir.path().join("boxes");
    ok(&common::experiment(
        "boxes",
        [
            "--boxes",
            "1",
            "--runs",
            "1",
            "--frames",
            "4",
            "--evals",
            "60",
            "--downsample",
            "16",
            "--seed",
            "3",
            "--filters",
            "cpf",
            "--quiet",
        ],
        &boxes_out,
    ));
    let cell = read(&boxes_out.join("cells/1boxes_cpf_run0.csv"));
    let boxes_row: Vec<&str> = cell.lines().nth(1).unwrap().split(',').collect();
    // boxes,dims,filter,blocks,run,<metrics…>,ms
    assert_eq!(boxes_row[5..10], rows[0][4..9]);

    // Resuming computes nothing and gives the same table.
    let again = ok(&ablation(TINY, &out));
    assert!(again.contains("ablation: 4 runs"), "{again}");
    assert_eq!(
        without_last_column(&csv, ','),
        without_last_column(&read(&out.join("summary.csv")), ',')
    );
}

#[test]
fn bad_flags_exit_2_with_one_line_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let cases: &[(&[&str], &str)] = &[
        (&["--variants", "colour=red"], "--variants"),
        (&["--variants", "noise-scale=0"], "--variants"),
        (&["--variants", "base", "base"], "--variants"),
        (&["--variants", "p-occlude=0.9"], "--variants"),
        (&["--scenarios", "windy"], "--scenarios"),
        (&["--scenarios", "fast,fast"], "--scenarios"),
        (&["--runs", "0"], "--runs"),
        (&["--noise-scale", "0"], "--noise-scale"),
        (&["--filters", "kf"], "--filters"),
    ];
    for (args, flag) in cases {
        let o = ablation(args, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(flag),
            "{args:?}: {err}"
        );
        assert!(!out.exists(), "{args:?} created the output directory");
    }
}
