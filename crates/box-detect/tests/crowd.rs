//! Twelve different boxes on one table, 640×480 Kinect-simulated depth
//! detected at the default 320×240: identities come from the sizes alone.
//! Bound 2 cm / 5° (the noisy 320×240 bound of `scenes.rs`); every box
//! must be assigned within it.

mod common;

use box_detect::{DetectConfig, detect};
use common::*;

#[test]
fn twelve_boxes_kinect() {
    let sizes = TWELVE.to_vec();
    for seed in 0..2u64 {
        if std::env::var("BOX_DETECT_SEED").is_ok_and(|s| s != seed.to_string()) {
            continue;
        }
        let world = twelve(500 + seed);
        let (cam, d, truth) = render(&sizes, &world, 1, Some(61 + seed));
        let t0 = std::time::Instant::now();
        let det = detect(&frame(&cam, &d), &sizes, &DetectConfig::default(), None).unwrap();
        eprintln!("seed {seed}: detect took {:?}", t0.elapsed());
        let mut ok = 0;
        let mut worst = (0.0f64, 0.0f64);
        for b in 0..12 {
            match &det.assigned[b] {
                Some(h) => {
                    let (dt, dr) = box_detect::symmetric_error(&h.pose, &truth[b], sizes[b]);
                    eprintln!(
                        "seed {seed} box {b}: {:.1} mm {:.2}° truth {:.3?} got {:.3?} score {:.0}",
                        dt * 1e3,
                        dr.to_degrees(),
                        truth[b].translation.vector.as_slice(),
                        h.pose.translation.vector.as_slice(),
                        h.score
                    );
                    if dt < 0.02 && dr.to_degrees() < 5.0 {
                        ok += 1;
                    }
                    worst = (worst.0.max(dt), worst.1.max(dr.to_degrees()));
                }
                None => eprintln!("seed {seed} box {b}: unassigned"),
            }
        }
        eprintln!(
            "seed {seed}: {ok}/12, worst {:.1} mm / {:.2}°",
            worst.0 * 1e3,
            worst.1
        );
        assert_eq!(
            ok, 12,
            "seed {seed}: only {ok} of 12 boxes within 2 cm / 5°"
        );
    }
}
