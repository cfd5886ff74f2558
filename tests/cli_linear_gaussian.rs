//! End-to-end tests of `cpf-tracker experiment linear-gaussian`: a tiny grid
//! writes every file with the documented headers; bad flags exit with code 2
//! and one line naming the flag.

use std::path::Path;
use std::process::{Command, Output};

fn cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cpf-tracker"))
        .args(["experiment", "linear-gaussian"])
        .args(args)
        .output()
        .expect("run cpf-tracker")
}

fn tiny(out: &Path) -> Vec<String> {
    [
        "--dims", "1,3", "--rhos", "0,0.5", "--runs", "2", "--steps", "10", "--evals", "120",
        "--seed", "4", "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain(std::iter::once(out.display().to_string()))
    .collect()
}

fn run_tiny(out: &Path) -> Output {
    let args = tiny(out);
    cli(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

#[test]
fn tiny_grid_writes_every_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lg");
    let o = run_tiny(&out);
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );

    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let mut lines = summary.lines();
    assert_eq!(lines.next(), Some("dim,rho,filter,rmse_mean,rmse_std"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2 * 2 * 4);
    for r in &rows {
        assert_eq!(r.len(), 5);
        assert!(
            ["kalman", "pf", "cpf_exact", "cpf_approx"].contains(&r[2]),
            "{r:?}"
        );
        let mean: f64 = r[3].parse().unwrap();
        let std: f64 = r[4].parse().unwrap();
        assert!(mean > 0.0 && mean.is_finite() && std >= 0.0);
    }
    // One cell per (dim, rho), filters in the documented order.
    for cell in rows.chunks(4) {
        let names: Vec<&str> = cell.iter().map(|r| r[2]).collect();
        assert_eq!(names, ["kalman", "pf", "cpf_exact", "cpf_approx"]);
    }

    let p = std::fs::read_to_string(out.join("p_better.csv")).unwrap();
    let mut lines = p.lines();
    assert_eq!(lines.next(), Some("dim,rho,exact,approx"));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 4);
    assert!(rows[0].starts_with("1,0,"));
    for r in rows {
        for v in r.split(',').skip(2) {
            let v: f64 = v.parse().unwrap();
            assert!((0.0..=1.0).contains(&v));
        }
    }
    // D = 5 and rho = 0.4 are not in this grid, so the line plots are skipped.
    for f in ["heatmap_exact.png", "heatmap_approx.png"] {
        let img = image::open(out.join(f)).unwrap();
        assert!(img.width() > 100 && img.height() > 100);
    }
    assert!(!out.join("error_vs_rho_d5.png").exists());
    assert!(!out.join("error_vs_dim_rho0.4.png").exists());
    // No temporary files left behind.
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.starts_with('.'), "left {name}");
    }

    // Same seed, same numbers.
    let out2 = dir.path().join("lg2");
    assert!(run_tiny(&out2).status.success());
    assert_eq!(
        summary,
        std::fs::read_to_string(out2.join("summary.csv")).unwrap()
    );
}

#[test]
fn line_plots_are_written_when_the_grid_has_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lg");
    let o = cli(&[
        "--dims",
        "2,5",
        "--rhos",
        "0.4,0.8",
        "--runs",
        "1",
        "--steps",
        "5",
        "--evals",
        "50",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    for f in ["error_vs_rho_d5.png", "error_vs_dim_rho0.4.png"] {
        assert!(image::open(out.join(f)).is_ok(), "{f}");
    }
}

#[test]
fn bad_flags_exit_2_with_one_line_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let o = out.to_str().unwrap();
    let cases: [(&[&str], &str); 8] = [
        (&["--dims", "0"], "--dims"),
        (&["--dims", ""], "--dims"),
        (&["--dims", "2,x"], "--dims"),
        (&["--rhos", ""], "--rhos"),
        (&["--dims", "5", "--rhos", "-0.3"], "--rhos"),
        (&["--rhos", "1.0"], "--rhos"),
        (&["--dims", "50", "--evals", "49"], "--evals"),
        (&["--runs", "0"], "--runs"),
    ];
    for (args, flag) in cases {
        let mut all: Vec<&str> = args.to_vec();
        all.extend(["--steps", "2", "--out", o]);
        let r = cli(&all);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {stderr}");
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{args:?}: {stderr}");
        assert!(
            lines[0].starts_with("error: ") && lines[0].contains(flag),
            "{args:?}: {stderr}"
        );
        assert!(!stderr.contains("panicked"));
    }
    assert!(
        !out.exists(),
        "a failed run must not create the output directory"
    );
}
