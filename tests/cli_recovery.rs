//! End-to-end tests of `cpf-tracker track`'s lost-track detection and
//! recovery: `poses.csv` gains `confidence` and `lost` columns after the
//! existing ones, runs are deterministic, and bad `--recover*` flags fail
//! with one line naming the flag and exit code 2.

use std::path::Path;

mod common;

use common::{assert_fails_cleanly, ok, read, simulate, track};

const HEADER: &str = "frame,time,object,tx,ty,tz,qx,qy,qz,qw,confidence,lost";

fn rows(out: &Path) -> Vec<Vec<String>> {
    let text = read(&out.join("poses.csv"));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(HEADER));
    lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

#[test]
fn poses_csv_has_confidence_and_lost_columns() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = tmp.path().join("seq");
    simulate(&seq, 2, 6);
    let out = tmp.path().join("out");
    ok(&track(
        &seq,
        &out,
        &["--quiet", "--evals", "600", "--seed", "3"],
    ));
    let r = rows(&out);
    assert_eq!(r.len(), 6 * 2);
    for row in &r {
        assert_eq!(row.len(), 12, "{row:?}");
        // Empty when too few pixels were unoccluded, else in [0, 1]; the
        // simulator keeps both boxes at least half visible, and tracked
        // from their true poses they agree with the observation.
        let c: f64 = row[10].parse().unwrap_or_else(|_| panic!("{row:?}"));
        assert!((0.7..=1.0).contains(&c), "{row:?}");
        assert_eq!(row[11], "0", "{row:?}");
    }
    // Deterministic for a seed; recovery is off by default, and on, with
    // nothing lost here, the run is the same.
    let again = tmp.path().join("again");
    ok(&track(
        &seq,
        &again,
        &["--quiet", "--evals", "600", "--seed", "3"],
    ));
    assert_eq!(read(&out.join("poses.csv")), read(&again.join("poses.csv")));
    let on = tmp.path().join("on");
    ok(&track(
        &seq,
        &on,
        &[
            "--quiet",
            "--evals",
            "600",
            "--seed",
            "3",
            "--recover",
            "on",
        ],
    ));
    assert_eq!(read(&out.join("poses.csv")), read(&on.join("poses.csv")));
}

#[test]
fn bad_recovery_flags_fail_with_one_line_naming_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = tmp.path().join("seq");
    simulate(&seq, 1, 2);
    let out = tmp.path().join("out");
    for (args, needle) in [
        (&["--recover-below", "1.5"][..], "--recover-below"),
        (&["--recover-found", "0.2"][..], "--recover-found"),
        (&["--recover-after", "0"][..], "--recover-after"),
        (&["--recover-sigmas", "nan"][..], "--recover-sigmas"),
        (&["--recover-max-speed", "-1"][..], "--recover-max-speed"),
        (
            &["--recover-region-share", "0"][..],
            "--recover-region-share",
        ),
        (
            &["--recover-spread-mm", "30", "--recover-max-spread-mm", "20"][..],
            "--recover-max-spread-mm",
        ),
        (&["--recover", "maybe"][..], "--recover"),
        (&["--recover-after", "x"][..], "--recover-after"),
    ] {
        let o = track(&seq, &out, &[&["--quiet"], args].concat());
        assert_fails_cleanly(&o, &[needle], &out);
    }
}
