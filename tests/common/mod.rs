//! Helpers shared by the end-to-end CLI tests: running the built
//! `cpf-tracker` (and its experiments), simulating a small sequence,
//! checking that a run succeeded or that bad input fails cleanly, and
//! reading outputs without their timing column.
// Each test crate uses a different subset.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Output};

/// The built `cpf-tracker` binary.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cpf-tracker"))
}

/// `cpf-tracker simulate` of `boxes` boxes and `frames` frames (seed 4) into `dir`.
pub fn simulate(dir: &Path, boxes: usize, frames: usize) {
    let out = bin()
        .args([
            "simulate",
            "--boxes",
            &boxes.to_string(),
            "--frames",
            &frames.to_string(),
        ])
        .args(["--seed", "4", "--quiet", "--out"])
        .arg(dir)
        .output()
        .expect("run simulate");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `cpf-tracker track seq --out out extra…`.
pub fn track(seq: &Path, out: &Path, extra: &[&str]) -> Output {
    bin()
        .arg("track")
        .arg(seq)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("run track")
}

/// Exit code 2 and one line on stderr starting `error: ` and containing
/// every needle, no panic.
pub fn assert_one_error_line(o: &Output, needles: &[&str]) {
    assert_eq!(
        o.status.code(),
        Some(2),
        "stdout {}",
        String::from_utf8_lossy(&o.stdout)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} in {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

/// [`assert_one_error_line`], and no finished-looking summary or poses
/// under `out`.
pub fn assert_fails_cleanly(o: &Output, needles: &[&str], out: &Path) {
    assert_one_error_line(o, needles);
    assert!(
        !out.join("summary.csv").exists(),
        "no finished-looking summary"
    );
    assert!(!out.join("poses.csv").exists(), "no finished-looking poses");
}

/// `cpf-tracker experiment <name> args… --out out`.
pub fn experiment<S: AsRef<OsStr>>(
    name: &str,
    args: impl IntoIterator<Item = S>,
    out: &Path,
) -> Output {
    bin()
        .args(["experiment", name])
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run cpf-tracker")
}

/// Asserts that the run succeeded (showing its output otherwise); returns
/// its stdout.
pub fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The text of the file `p` (panics naming it).
pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `text` with the last `|`-separated column of every table row (and the
/// last comma-separated field of every CSV line) dropped: the timings.
pub fn without_last_column(text: &str, sep: char) -> Vec<String> {
    text.lines()
        .map(|l| {
            let l = l.trim_end_matches('|').trim_end();
            l.rsplit_once(sep).map_or(l, |(head, _)| head).to_string()
        })
        .collect()
}
