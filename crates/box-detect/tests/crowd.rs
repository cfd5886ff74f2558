//! Twelve different boxes on one table, 640×480 Kinect-simulated depth
//! detected at the default 320×240: identities come from the sizes alone.

mod common;

use box_detect::{DetectConfig, detect};
use common::*;

#[test]
fn twelve_boxes_kinect() {
    let sizes = TWELVE.to_vec();
    for seed in 0..2u64 {
        let world = twelve(500 + seed);
        let (cam, d, truth) = render(&sizes, &world, 1, Some(61 + seed));
        let det = detect(&frame(&cam, &d), &sizes, &DetectConfig::default(), None).unwrap();
        let mut ok = 0;
        for b in 0..12 {
            match &det.assigned[b] {
                Some(h) => {
                    let (dt, dr) = box_detect::symmetric_error(&h.pose, &truth[b], sizes[b]);
                    eprintln!("seed {seed} box {b}: {:.1} mm {:.2}°", dt * 1e3, dr.to_degrees());
                    if dt < 0.02 && dr.to_degrees() < 5.0 {
                        ok += 1;
                    }
                }
                None => eprintln!("seed {seed} box {b}: unassigned"),
            }
        }
        eprintln!("seed {seed}: {ok}/12");
    }
}
