//! `cpf-tracker experiment boxes` end to end on a tiny grid: the CSV schema
//! and the other outputs, determinism, resuming after an interruption (only
//! the missing cell is recomputed), refusing a directory made with other
//! flags, and bad flags exiting 2 with one line naming the flag.

mod common;

use std::path::Path;
use std::process::Output;

use common::{ok, read, without_last_column};

const HEADER: &str = "boxes,dims,filter,blocks,run,trans_rmse_mm,rot_rmse_deg,visible_trans_rmse_mm,visible_rot_rmse_deg,lost_share,ms_per_frame";

/// The tiny grid: 2 box counts × 3 filters × 1 run, 4 frames at 40×30.
const TINY: &[&str] = &[
    "--boxes",
    "1,2",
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
    "--quiet",
];

fn boxes(args: &[&str], out: &Path) -> Output {
    common::experiment("boxes", args, out)
}

/// `summary.csv` (or a cell file) without the machine-dependent
/// ms_per_frame column.
fn without_timing(csv: &str) -> Vec<String> {
    without_last_column(csv, ',')
}

#[test]
fn tiny_grid_writes_the_schema_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a");
    let stdout = ok(&boxes(TINY, &out));
    assert!(stdout.contains("6 cells computed, 0 skipped"), "{stdout}");
    assert!(stdout.contains("2 sequences simulated"), "{stdout}");

    let csv = read(&out.join("summary.csv"));
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(HEADER));
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 6, "{csv}");
    let mut expected = Vec::new();
    for n in [1usize, 2] {
        for (filter, blocks) in [("pf", 1), ("cpf", 6 * n), ("cpf-object", n)] {
            expected.push((n, filter.to_string(), blocks));
        }
    }
    for (row, (n, filter, blocks)) in rows.iter().zip(&expected) {
        assert_eq!(row.len(), 11, "{row:?}");
        assert_eq!(row[0].parse::<usize>().unwrap(), *n);
        assert_eq!(row[1].parse::<usize>().unwrap(), 6 * n);
        assert_eq!(&row[2], filter);
        assert_eq!(row[3].parse::<usize>().unwrap(), *blocks);
        assert_eq!(row[4], "0");
        for v in &row[5..] {
            let x: f64 = v.parse().unwrap();
            assert!(x.is_finite() && x >= 0.0, "{row:?}");
        }
        // A tracker that tracks: errors of a few cm / degrees at most.
        assert!(row[5].parse::<f64>().unwrap() < 100.0, "{row:?}");
    }

    let md = read(&out.join("summary.md"));
    assert!(md.contains("| boxes | dims | filter |"), "{md}");
    let table_rows = md
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains(" ± "))
        .count();
    assert_eq!(table_rows, 6, "{md}");
    assert!(md.contains("| 2 | 12 | cpf | 12 | 5 |"), "{md}");
    let img = image::open(out.join("rmse_vs_dims.png")).expect("a PNG plot");
    assert!(img.width() > img.height(), "two panels side by side");
    for n in [1, 2] {
        let seq = out.join(format!("sequences/{n}boxes"));
        assert!(seq.join("sequence.ron").is_file(), "{}", seq.display());
    }
    assert!(out.join("params.ron").is_file());
    assert_eq!(std::fs::read_dir(out.join("cells")).unwrap().count(), 6);

    // Same flags, fresh directory: the same numbers.
    let out_b = dir.path().join("b");
    ok(&boxes(TINY, &out_b));
    assert_eq!(
        without_timing(&csv),
        without_timing(&read(&out_b.join("summary.csv")))
    );
}

#[test]
fn resume_recomputes_only_the_missing_cell() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    ok(&boxes(TINY, &out));
    let first = read(&out.join("summary.csv"));
    let cell = out.join("cells/2boxes_cpf_run0.csv");
    let cell_before = read(&cell);

    // An interrupted run: one cell and the summaries missing.
    std::fs::remove_file(&cell).unwrap();
    std::fs::remove_file(out.join("summary.csv")).unwrap();
    std::fs::remove_file(out.join("summary.md")).unwrap();
    let stdout = ok(&boxes(TINY, &out));
    assert!(stdout.contains("1 cells computed, 5 skipped"), "{stdout}");
    assert!(
        stdout.contains("0 sequences simulated, 1 reused"),
        "{stdout}"
    );
    assert_eq!(
        without_timing(&first),
        without_timing(&read(&out.join("summary.csv")))
    );
    assert_eq!(without_timing(&cell_before), without_timing(&read(&cell)));
    assert!(out.join("summary.md").is_file());

    // Nothing missing: nothing recomputed.
    let stdout = ok(&boxes(TINY, &out));
    assert!(stdout.contains("0 cells computed, 6 skipped"), "{stdout}");

    // Other flags into the same directory: refused, naming the flag.
    let mut other: Vec<&str> = TINY.to_vec();
    let i = other.iter().position(|a| *a == "--frames").unwrap();
    other[i + 1] = "5";
    let o = boxes(&other, &out);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: --frames:"), "{err}");
    assert_eq!(
        without_timing(&first),
        without_timing(&read(&out.join("summary.csv")))
    );
    // ... unless --force, which starts over.
    other.push("--force");
    let stdout = ok(&boxes(&other, &out));
    assert!(stdout.contains("6 cells computed, 0 skipped"), "{stdout}");
    assert!(stdout.contains("2 sequences simulated"), "{stdout}");
}

#[test]
fn a_store_from_before_the_visible_columns_needs_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("old");
    ok(&boxes(TINY, &out));
    // Rewrite one cell as the previous version wrote it.
    let cell = out.join("cells/1boxes_pf_run0.csv");
    let text = read(&cell);
    let row: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
    let old = format!(
        "boxes,dims,filter,blocks,run,trans_rmse_mm,rot_rmse_deg,ms_per_frame\n{},{}\n",
        row[..7].join(","),
        row[10]
    );
    std::fs::write(&cell, old).unwrap();
    let o = boxes(TINY, &out);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--force"), "{err}");
    let mut forced = TINY.to_vec();
    forced.push("--force");
    let stdout = ok(&boxes(&forced, &out));
    assert!(stdout.contains("6 cells computed, 0 skipped"), "{stdout}");
}

#[test]
fn the_paper_flag_selects_the_authors_settings() {
    // --paper with the grid flags overridden runs the tiny grid with the
    // authors' settings, recorded in params.ron: the same cells as spelling
    // the settings out.
    let dir = tempfile::tempdir().unwrap();
    let mut paper = TINY.to_vec();
    paper.extend(["--paper", "--filters", "cpf"]);
    let a = dir.path().join("paper");
    ok(&boxes(&paper, &a));
    let mut spelled = TINY.to_vec();
    spelled.extend([
        "--filters",
        "cpf",
        "--process",
        "paper",
        "--scheme",
        "multinomial",
        "--resample-when",
        "kl:2",
    ]);
    let b = dir.path().join("spelled");
    ok(&boxes(&spelled, &b));
    assert_eq!(
        without_timing(&read(&a.join("summary.csv"))),
        without_timing(&read(&b.join("summary.csv")))
    );
    assert!(read(&a.join("params.ron")).contains("process: \"paper\""));
    // ... and differs from the default process model.
    let mut default = TINY.to_vec();
    default.extend(["--filters", "cpf"]);
    let c = dir.path().join("default");
    ok(&boxes(&default, &c));
    assert_ne!(
        without_timing(&read(&a.join("summary.csv"))),
        without_timing(&read(&c.join("summary.csv")))
    );
}

#[test]
fn bad_flags_exit_2_with_one_line_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let cases: &[(&[&str], &str)] = &[
        (&["--boxes", ""], "--boxes"),
        (&["--boxes", "1,0"], "--boxes"),
        (&["--boxes", "1,x"], "--boxes"),
        (&["--boxes", "3,3"], "--boxes"),
        (&["--runs", "0"], "--runs"),
        (&["--frames", "0"], "--frames"),
        (&["--filters", "pf,kf"], "--filters"),
        (&["--filters", ""], "--filters"),
        (&["--downsample", "0"], "--downsample"),
        // 2 boxes need 12 blocks for the per-coordinate CPF.
        (&["--boxes", "1,2", "--evals", "11"], "--evals"),
        (&["--runs=-1"], "--runs"),
        (&["--process", "brownian"], "--process"),
        (&["--noise-scale", "0"], "--noise-scale"),
        (&["--noise-scale", "NaN"], "--noise-scale"),
        (&["--p-occlude", "1.5"], "--p-occlude"),
        (&["--p-occlude", "0.8"], "--p-stay-occluded"),
    ];
    for (args, flag) in cases {
        let o = boxes(args, &out);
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

#[test]
fn help_describes_every_flag() {
    let o = common::bin()
        .args(["experiment", "boxes", "--help"])
        .output()
        .unwrap();
    let help = ok(&o);
    for flag in [
        "--boxes",
        "--runs",
        "--frames",
        "--evals",
        "--filters",
        "--seed",
        "--downsample",
        "--paper",
        "--force",
        "--out",
        "--process",
        "--noise-scale",
        "--p-occlude",
        "--p-stay-occluded",
    ] {
        assert!(help.contains(flag), "{flag} missing from\n{help}");
    }
}
