//! Tracking accuracy on small simulated sequences (generated in the test by
//! the simulator, Kinect artefacts on), 30 frames at 30 Hz, 80×60.

use indicatif::ProgressBar;
use tracker::simulate::{SimConfig, simulate_in_memory};
use tracker::track::{BlockKind, FilterKind, TrackConfig, TrackResult, track_sequence};

fn run(boxes: usize, seed: u64, cfg: &TrackConfig) -> TrackResult {
    let sim = SimConfig {
        boxes,
        frames: 30,
        seed,
        ..SimConfig::default()
    };
    let seq = simulate_in_memory(&sim, &ProgressBar::hidden()).expect("simulate");
    track_sequence(&seq, cfg, &mut |_, _| {}).expect("track")
}

fn report(name: &str, r: &TrackResult) -> (f64, f64) {
    let m = r.metrics.as_ref().expect("ground truth");
    let t = m.all.trans_rmse_m * 1e3;
    let a = m.all.rot_rmse_rad.to_degrees();
    eprintln!(
        "{name}: trans {t:.2} mm, rot {a:.2} deg, {:.1} ms/frame, {} particles, {} resamples",
        r.ms_per_frame(),
        r.particles,
        r.resamples
    );
    (t, a)
}

#[test]
fn one_box_cpf() {
    let r = run(1, 1, &TrackConfig::default());
    let (t, a) = report("1 box cpf", &r);
    assert!(t < 10.0 && a < 5.0, "{t} mm {a} deg");
}

#[test]
fn three_boxes_cpf() {
    let r = run(3, 2, &TrackConfig::default());
    let (t, a) = report("3 boxes cpf", &r);
    assert!(t < 10.0 && a < 5.0, "{t} mm {a} deg");
}

#[test]
fn three_boxes_pf_and_object_blocks() {
    let pf = TrackConfig { filter: FilterKind::Pf, ..Default::default() };
    report("3 boxes pf", &run(3, 2, &pf));
    let ob = TrackConfig { blocks: BlockKind::Object, ..Default::default() };
    report("3 boxes cpf object", &run(3, 2, &ob));
}
