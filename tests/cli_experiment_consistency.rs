//! `cpf-tracker experiment consistency` end to end: on a simulated sequence
//! whose ground truth is withheld (copied without it), the protocol — each
//! run's deviation from the mean of all runs — ranks the PF and the CPF the
//! way their ground-truth RMSE does; the ground truth does not change a
//! single tracked pose; reruns resume; other flags are refused unless
//! `--force`; bad input exits 2 with one line naming the flag or file.

mod common;

use std::ffi::OsStr;
use std::path::Path;
use std::process::Output;

use common::{assert_fails_cleanly, bin, ok, read, simulate};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use sequence::{Sequence, SequenceDef};
use tracker::metrics::MetricsAccumulator;

const HEADER: &str = "sequence,filter,run,trans_dev_mm,rot_dev_deg";

/// 5 boxes (30 dimensions) at 600 evaluations per frame: the PF's 600
/// particles fall behind the CPF's 30 blocks of 20.
/// Runs per filter (the `--runs` of [`FLAGS`]).
const RUNS: usize = 4;

const FLAGS: &[&str] = &[
    "--filters",
    "pf,cpf",
    "--runs",
    "4",
    "--evals",
    "600",
    "--downsample",
    "8",
    "--seed",
    "0",
    "--quiet",
];

fn consistency(dirs: &[&Path], args: &[&str], out: &Path) -> Output {
    let dirs = dirs.iter().map(|d| d.as_os_str());
    common::experiment("consistency", dirs.chain(args.iter().map(OsStr::new)), out)
}

/// Copies the sequence in `from` to `to` without its ground truth.
fn copy_without_ground_truth(from: &Path, to: &Path) {
    let mut def: SequenceDef = ron::from_str(&read(&from.join("sequence.ron"))).unwrap();
    assert!(def.ground_truth.is_some());
    def.ground_truth = None;
    std::fs::create_dir_all(to.join("depth")).unwrap();
    for f in &def.frames {
        std::fs::copy(from.join(&f.depth), to.join(&f.depth)).unwrap();
    }
    let text = ron::ser::to_string_pretty(&def, ron::ser::PrettyConfig::new()).unwrap();
    std::fs::write(to.join("sequence.ron"), text).unwrap();
    assert!(Sequence::load(to).unwrap().ground_truth().is_none());
}

/// Mean (translation, rotation) deviation per filter from `summary.csv`.
fn mean_deviation(csv: &str, filter: &str) -> (f64, f64) {
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(HEADER));
    let rows: Vec<(f64, f64)> = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|r| r[1] == filter)
        .map(|r| (r[3].parse().unwrap(), r[4].parse().unwrap()))
        .collect();
    assert_eq!(rows.len(), RUNS, "{csv}");
    let n = rows.len() as f64;
    (
        rows.iter().map(|r| r.0).sum::<f64>() / n,
        rows.iter().map(|r| r.1).sum::<f64>() / n,
    )
}

/// The ground-truth RMSE (mm, deg) of one stored run, by the tracker's own
/// metrics.
fn ground_truth_rmse(run_file: &Path, seq: &Sequence) -> (f64, f64) {
    let gt = seq.ground_truth().unwrap();
    let shapes: Vec<_> = seq.objects().iter().map(|o| o.shape).collect();
    let n = shapes.len();
    let mut reader = csv::Reader::from_path(run_file).unwrap();
    let poses: Vec<Isometry3<f64>> = reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            let v: Vec<f64> = (2..9).map(|i| r[i].parse().unwrap()).collect();
            Isometry3::from_parts(
                Translation3::new(v[0], v[1], v[2]),
                UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5])),
            )
        })
        .collect();
    assert_eq!(poses.len(), n * seq.frame_count());
    let mut acc = MetricsAccumulator::new(&shapes);
    for (f, row) in poses.chunks(n).enumerate() {
        acc.add_frame(row, &gt[f]);
    }
    let m = acc.finish().all;
    (m.trans_rmse_m * 1e3, m.rot_rmse_rad.to_degrees())
}

#[test]
fn without_ground_truth_the_protocol_ranks_pf_and_cpf_as_ground_truth_does() {
    let dir = tempfile::tempdir().unwrap();
    let with_gt = dir.path().join("with-gt");
    simulate(&with_gt, 5, 15);
    let recording = dir.path().join("recording");
    copy_without_ground_truth(&with_gt, &recording);

    let out = dir.path().join("out");
    let stdout = ok(&consistency(&[&recording], FLAGS, &out));
    assert!(stdout.contains("8 runs tracked, 0 reused"), "{stdout}");
    let csv = read(&out.join("summary.csv"));
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(HEADER));
    let name = recording.display().to_string();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2 * RUNS, "{csv}");
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row[0], name);
        assert_eq!(row[1], if i < RUNS { "pf" } else { "cpf" });
        assert_eq!(row[2], (i % RUNS).to_string());
        for v in &row[3..] {
            let x: f64 = v.parse().unwrap();
            assert!(x.is_finite() && x > 0.0, "{row:?}");
        }
    }
    let md = read(&out.join("summary.md"));
    assert!(md.contains("| 0 | "), "{md}");
    assert!(md.contains(" | 5 | 15 | cpf | 30 | 20 | "), "{md}");
    let table_rows = md
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains(" ± "))
        .count();
    assert_eq!(table_rows, 2, "{md}");
    let img = image::open(out.join("deviation.png")).expect("a PNG plot");
    assert!(img.width() > img.height(), "two panels side by side");

    // The ranking: PF runs deviate more than CPF runs, as their errors
    // against the withheld ground truth say they should.
    let (pf_t, pf_r) = mean_deviation(&csv, "pf");
    let (cpf_t, cpf_r) = mean_deviation(&csv, "cpf");
    let seq = Sequence::load(&with_gt).unwrap();
    let gt_mean = |filter: &str| {
        let v: Vec<(f64, f64)> = (0..RUNS)
            .map(|r| ground_truth_rmse(&out.join(format!("runs/0-{filter}-{r}.csv")), &seq))
            .collect();
        (
            v.iter().map(|x| x.0).sum::<f64>() / RUNS as f64,
            v.iter().map(|x| x.1).sum::<f64>() / RUNS as f64,
        )
    };
    let (gt_pf_t, gt_pf_r) = gt_mean("pf");
    let (gt_cpf_t, gt_cpf_r) = gt_mean("cpf");
    let report = format!(
        "deviation pf {pf_t:.2} mm {pf_r:.2}°, cpf {cpf_t:.2} mm {cpf_r:.2}°; \
         ground truth pf {gt_pf_t:.2} mm {gt_pf_r:.2}°, cpf {gt_cpf_t:.2} mm {gt_cpf_r:.2}°"
    );
    // The budget makes the PF clearly worse against the truth ...
    assert!(gt_pf_t > 1.5 * gt_cpf_t, "{report}");
    assert!(gt_pf_r > 1.5 * gt_cpf_r, "{report}");
    // ... and the protocol, without the truth, ranks them the same way.
    assert!(pf_t > 1.5 * cpf_t, "{report}");
    assert!(pf_r > 1.5 * cpf_r, "{report}");
    eprintln!("{report}");

    // Ground truth in the directory changes no tracked pose: a CPF run of
    // the original (with ground truth) equals the recording's, byte for byte.
    let out_gt = dir.path().join("out-gt");
    let one_cpf = [
        "--filters",
        "cpf",
        "--runs",
        "1",
        "--evals",
        "600",
        "--seed",
        "0",
        "--quiet",
    ];
    ok(&consistency(&[&with_gt], &one_cpf, &out_gt));
    assert_eq!(
        read(&out_gt.join("runs/0-cpf-0.csv")),
        read(&out.join("runs/0-cpf-0.csv"))
    );

    // Rerun: nothing tracked again, the same summary.
    let stdout = ok(&consistency(&[&recording], FLAGS, &out));
    assert!(stdout.contains("0 runs tracked, 8 reused"), "{stdout}");
    assert_eq!(read(&out.join("summary.csv")), csv);
    // An interrupted run: one run and the summaries missing.
    std::fs::remove_file(out.join("runs/0-pf-1.csv")).unwrap();
    std::fs::remove_file(out.join("summary.csv")).unwrap();
    std::fs::remove_file(out.join("summary.md")).unwrap();
    let stdout = ok(&consistency(&[&recording], FLAGS, &out));
    assert!(stdout.contains("1 runs tracked, 7 reused"), "{stdout}");
    assert_eq!(read(&out.join("summary.csv")), csv);

    // Other flags: refused, naming the first that differs, outputs kept.
    let mut other: Vec<&str> = FLAGS.to_vec();
    let i = other.iter().position(|a| *a == "--evals").unwrap();
    other[i + 1] = "480";
    let o = consistency(&[&recording], &other, &out);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: --evals:"), "{err}");
    assert_eq!(read(&out.join("summary.csv")), csv);
    let o = consistency(&[&with_gt], FLAGS, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.starts_with("error: DIR:"), "{err}");
    // ... unless --force, which starts over.
    let stdout = ok(&consistency(
        &[&recording],
        &[&one_cpf[..], &["--force"][..]].concat(),
        &out,
    ));
    assert!(stdout.contains("1 runs tracked, 0 reused"), "{stdout}");
    assert_eq!(std::fs::read_dir(out.join("runs")).unwrap().count(), 1);
}

#[test]
fn bad_input_exits_2_with_one_line_naming_the_flag_or_file() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    simulate(&seq, 1, 2);
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let missing = dir.path().join("missing");
    let out = dir.path().join("never");
    let quick: &[&str] = &["--evals", "60", "--runs", "1", "--quiet"];
    let cases: &[(&[&Path], &[&str], &str)] = &[
        (&[&missing], quick, "missing"),
        (&[&empty], quick, "empty"),
        (&[&seq, &seq], quick, "DIR"),
        (&[&seq], &["--runs", "0"], "--runs"),
        (&[&seq], &["--runs=-1"], "--runs"),
        (&[&seq], &["--filters", "pf,kf"], "--filters"),
        (&[&seq], &["--filters", "cpf,pf,cpf"], "--filters"),
        (&[&seq], &["--filters", ""], "--filters"),
        (&[&seq], &["--downsample", "0"], "--downsample"),
        // One box needs 6 blocks for the per-coordinate CPF.
        (&[&seq], &["--evals", "5"], "--evals"),
        (
            &[&seq],
            &["--evals", "5", "--filters", "pf", "--runs", "1"],
            "",
        ),
        (&[], quick, "DIR"),
    ];
    for (dirs, args, needle) in cases {
        let o = consistency(dirs, args, &out);
        if needle.is_empty() {
            // 5 evaluations are plenty for the PF's single block.
            ok(&o);
            std::fs::remove_dir_all(&out).unwrap();
            continue;
        }
        assert_fails_cleanly(&o, &[needle], &out);
        assert!(!out.exists(), "{args:?} created the output directory");
    }
    // DIR errors name the file that is missing.
    let o = consistency(&[&empty], quick, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("sequence.ron"), "{err}");
    // An OUT that is a file.
    let file = dir.path().join("file");
    std::fs::write(&file, "x").unwrap();
    let o = consistency(&[&seq], quick, &file);
    assert_fails_cleanly(&o, &["--out", "not a directory"], dir.path());
    assert_eq!(read(&file), "x");
}

#[test]
fn help_describes_every_flag() {
    let o = bin()
        .args(["experiment", "consistency", "--help"])
        .output()
        .unwrap();
    let help = ok(&o);
    for flag in [
        "DIR",
        "--runs",
        "--filters",
        "--evals",
        "--downsample",
        "--seed",
        "--force",
        "--out",
    ] {
        assert!(help.contains(flag), "{flag} missing from\n{help}");
    }
}
