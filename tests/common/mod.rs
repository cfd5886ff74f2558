//! Helpers shared by the end-to-end CLI tests: running the built
//! `cpf-tracker`, simulating a small sequence, and checking that bad input
//! fails cleanly.
// Each test crate uses a different subset.
#![allow(dead_code)]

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

/// Exit code 2, one line on stderr starting `error: ` and containing every
/// needle, no panic, and no finished-looking summary or poses under `out`.
pub fn assert_fails_cleanly(o: &Output, needles: &[&str], out: &Path) {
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
    assert!(
        !out.join("summary.csv").exists(),
        "no finished-looking summary"
    );
    assert!(!out.join("poses.csv").exists(), "no finished-looking poses");
}
