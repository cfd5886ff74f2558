//! `--shard K/N` and `--merge` of `cpf-tracker experiment boxes` and
//! `experiment linear-gaussian` end to end: two shard processes running at
//! the same time into one store, then a merge, give what one process gives
//! (the box experiment's timings aside); a shard writes no summary; a merge
//! with cells missing says how many, writes nothing and exits 2; bad values
//! and `--force` with `--shard` exit 2 with one line; a linear-Gaussian
//! rerun computes nothing.

mod common;

use std::path::Path;
use std::process::{Child, Output, Stdio};

use common::{bin, ok, read, without_last_column};

/// The box grid: 2 box counts × 3 filters × 2 runs = 12 cells, so that both
/// shards of 2 need both sequences.
const BOXES: &[&str] = &[
    "--boxes",
    "1,2",
    "--runs",
    "2",
    "--frames",
    "3",
    "--downsample",
    "16",
    "--evals",
    "60",
    "--seed",
    "2",
    "--quiet",
];

/// The linear-Gaussian grid: 2 D × 2 rho × 3 runs = 12 trajectories; D = 5
/// and rho = 0.4 in the grid, so that every plot is drawn.
const LG: &[&str] = &[
    "--dims", "2,5", "--rhos", "0.4,-0.1", "--runs", "3", "--steps", "12", "--evals", "150",
    "--seed", "6",
];

fn args<'a>(experiment: &'a str, grid: &[&'a str], extra: &[&'a str], out: &Path) -> Vec<String> {
    ["experiment", experiment]
        .iter()
        .chain(grid)
        .chain(extra)
        .map(|s| s.to_string())
        .chain(["--out".to_string(), out.display().to_string()])
        .collect()
}

fn run(experiment: &str, grid: &[&str], extra: &[&str], out: &Path) -> Output {
    bin()
        .args(args(experiment, grid, extra, out))
        .output()
        .expect("run cpf-tracker")
}

fn spawn(experiment: &str, grid: &[&str], extra: &[&str], out: &Path) -> Child {
    bin()
        .args(args(experiment, grid, extra, out))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn cpf-tracker")
}

/// Runs shards 1/2 and 2/2 of `grid` at the same time into `out`.
fn two_shards_at_once(experiment: &str, grid: &[&str], out: &Path) -> [String; 2] {
    let a = spawn(experiment, grid, &["--shard", "1/2"], out);
    let b = spawn(experiment, grid, &["--shard", "2/2"], out);
    let a = a.wait_with_output().expect("wait for shard 1");
    let b = b.wait_with_output().expect("wait for shard 2");
    [ok(&a), ok(&b)]
}

/// Exit code 2 and one line on stderr, starting `error: ` + `prefix`.
fn fails_with(o: &Output, prefix: &str) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.starts_with(&format!("error: {prefix}")), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

/// Every file name under `dir` (recursively), relative, sorted.
fn tree(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().display().to_string());
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

#[test]
fn boxes_two_concurrent_shards_then_merge_equal_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let shared = dir.path().join("shared");
    let [a, b] = two_shards_at_once("boxes", BOXES, &shared);
    assert!(a.contains("shard 1/2: 6 cells computed"), "{a}");
    assert!(b.contains("shard 2/2: 6 cells computed"), "{b}");
    assert!(a.contains("no summary written"), "{a}");
    // Shards write cells and sequences, never a summary; the sequences
    // each finished once, complete, and no temporary directory is left.
    for name in ["summary.csv", "summary.md", "rmse_vs_dims.png"] {
        assert!(!shared.join(name).exists(), "{name} after the shards");
    }
    assert_eq!(std::fs::read_dir(shared.join("cells")).unwrap().count(), 12);
    let seqs = tree(&shared.join("sequences"));
    for n in [1, 2] {
        assert!(seqs.contains(&format!("{n}boxes/sequence.ron")), "{seqs:?}");
        assert_eq!(
            seqs.iter()
                .filter(|s| s.starts_with(&format!("{n}boxes/depth/")))
                .count(),
            3,
            "{seqs:?}"
        );
    }
    assert!(seqs.iter().all(|s| !s.starts_with('.')), "{seqs:?}");

    // The merge computes nothing.
    let m = ok(&run("boxes", BOXES, &["--merge"], &shared));
    assert!(m.contains("0 cells computed, 12 skipped"), "{m}");
    assert!(m.contains("0 sequences simulated"), "{m}");

    // One process, another directory.
    let single = dir.path().join("single");
    ok(&run("boxes", BOXES, &[], &single));
    let csv = |d: &Path| read(&d.join("summary.csv"));
    assert_eq!(
        without_last_column(&csv(&shared), ','),
        without_last_column(&csv(&single), ',')
    );
    assert_eq!(csv(&shared).lines().count(), 13);
    // summary.md: equal but for the ms/frame column of the table.
    let md = |d: &Path| read(&d.join("summary.md"));
    let (m1, m2) = (md(&shared), md(&single));
    assert_eq!(m1.lines().count(), m2.lines().count());
    for (l1, l2) in m1.lines().zip(m2.lines()) {
        if l1.starts_with("| ") && l1.contains(" ± ") {
            assert_eq!(without_last_column(l1, '|'), without_last_column(l2, '|'));
        } else {
            assert_eq!(l1, l2);
        }
    }
    assert_eq!(
        read(&shared.join("params.ron")),
        read(&single.join("params.ron"))
    );
    assert!(image::open(shared.join("rmse_vs_dims.png")).is_ok());
}

#[test]
fn boxes_merge_with_missing_cells_and_bad_shard_flags_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("part");
    // Only shard 2 of 3 has run: the merge names how many cells are missing
    // and writes nothing.
    let s = ok(&run("boxes", BOXES, &["--shard", "2/3"], &out));
    assert!(s.contains("4 cells computed"), "{s}");
    assert!(s.contains("8 cells left to the other shards"), "{s}");
    let o = run("boxes", BOXES, &["--merge"], &out);
    let err = fails_with(&o, "--merge: 8 of 12 cells are missing");
    assert!(err.contains("1boxes_pf_run0.csv"), "{err}");
    assert!(!out.join("summary.csv").exists());
    assert!(!out.join("summary.md").exists());
    // Rerunning the shard computes nothing.
    let s = ok(&run("boxes", BOXES, &["--shard", "2/3"], &out));
    assert!(s.contains("0 cells computed, 4 skipped"), "{s}");

    for (extra, prefix) in [
        (&["--shard", "0/3"][..], "--shard: 0/3"),
        (&["--shard", "4/3"], "--shard: 4/3"),
        (&["--shard", "x"], "--shard: expected K/N"),
        (
            &["--shard", "1/3", "--merge"],
            "--shard: cannot be combined with --merge",
        ),
        (
            &["--shard", "1/3", "--force"],
            "--shard: cannot be combined with --force",
        ),
        (
            &["--merge", "--force"],
            "--merge: cannot be combined with --force",
        ),
    ] {
        fails_with(&run("boxes", BOXES, extra, &out), prefix);
    }
    // The refused --force deleted nothing.
    assert_eq!(std::fs::read_dir(out.join("cells")).unwrap().count(), 4);
    // A merge of a directory that holds nothing: every cell missing, and
    // the directory is not created.
    let none = dir.path().join("none");
    fails_with(
        &run("boxes", BOXES, &["--merge"], &none),
        "--merge: 12 of 12 cells are missing",
    );
    assert!(!none.exists());
}

#[test]
fn linear_gaussian_two_concurrent_shards_then_merge_are_identical_to_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let shared = dir.path().join("shared");
    let [a, b] = two_shards_at_once("linear-gaussian", LG, &shared);
    assert!(a.contains("6 trajectories computed"), "{a}");
    assert!(b.contains("6 trajectories computed"), "{b}");
    assert!(!shared.join("summary.csv").exists());
    let m = ok(&run("linear-gaussian", LG, &["--merge"], &shared));
    assert!(m.contains("0 trajectories computed, 12 skipped"), "{m}");

    let single = dir.path().join("single");
    ok(&run("linear-gaussian", LG, &[], &single));
    // No timings here: every file is identical, plots included.
    let files = tree(&single);
    assert_eq!(files, tree(&shared));
    assert_eq!(files.iter().filter(|f| f.starts_with("cells/")).count(), 12);
    for f in [
        "summary.csv",
        "p_better.csv",
        "heatmap_exact.png",
        "heatmap_approx.png",
        "error_vs_rho_d5.png",
        "error_vs_dim_rho0.4.png",
        "params.ron",
    ] {
        assert!(files.contains(&f.to_string()), "{f} in {files:?}");
    }
    for f in &files {
        assert_eq!(
            std::fs::read(shared.join(f)).unwrap(),
            std::fs::read(single.join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn linear_gaussian_resumes_and_merges_only_a_complete_store() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lg");
    ok(&run("linear-gaussian", LG, &[], &out));
    let summary = read(&out.join("summary.csv"));
    let params = read(&out.join("params.ron"));
    assert!(params.contains("scheme: \"multinomial\""), "{params}");
    assert!(params.contains("resample_when: \"kl:2\""), "{params}");
    // A second run computes nothing and writes the same summary.
    let s = ok(&run("linear-gaussian", LG, &[], &out));
    assert!(s.contains("0 trajectories computed, 12 skipped"), "{s}");
    assert_eq!(read(&out.join("summary.csv")), summary);

    // Two trajectories lost: a merge refuses, naming how many, and leaves
    // the summary as it was; a plain rerun computes just those two.
    for f in ["d2_rho0.4_run1.csv", "d5_rho-0.1_run2.csv"] {
        std::fs::remove_file(out.join("cells").join(f)).unwrap();
    }
    let o = run("linear-gaussian", LG, &["--merge"], &out);
    let err = fails_with(&o, "--merge: 2 of 12 trajectories are missing");
    assert!(err.contains("d2_rho0.4_run1.csv"), "{err}");
    let s = ok(&run("linear-gaussian", LG, &[], &out));
    assert!(s.contains("2 trajectories computed, 10 skipped"), "{s}");
    assert_eq!(read(&out.join("summary.csv")), summary);

    // Other parameters: refused naming the flag; --force starts over.
    let o = run("linear-gaussian", LG, &["--scheme", "systematic"], &out);
    fails_with(&o, "--scheme:");
    let o = run(
        "linear-gaussian",
        LG,
        &["--scheme", "systematic", "--force"],
        &out,
    );
    let s = ok(&o);
    assert!(s.contains("12 trajectories computed, 0 skipped"), "{s}");
    for (extra, prefix) in [
        (&["--shard", "3/2"][..], "--shard: 3/2"),
        (
            &["--shard", "1/2", "--force"],
            "--shard: cannot be combined with --force",
        ),
        (
            &["--shard", "1/2", "--merge"],
            "--shard: cannot be combined with --merge",
        ),
    ] {
        fails_with(&run("linear-gaussian", LG, extra, &out), prefix);
    }
}

#[test]
fn help_describes_shard_and_merge() {
    for experiment in ["boxes", "linear-gaussian"] {
        let o = bin()
            .args(["experiment", experiment, "--help"])
            .output()
            .unwrap();
        let help = ok(&o);
        for flag in ["--shard <K/N>", "--merge", "--force"] {
            assert!(
                help.contains(flag),
                "{experiment}: {flag} missing from\n{help}"
            );
        }
    }
}
