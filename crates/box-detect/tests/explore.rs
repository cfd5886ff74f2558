mod common;
use box_detect::{DetectConfig, detect};
use common::*;

#[test]
fn explore() {
    for k in [2u32, 8] {
        for noise in [None, Some(3u64)] {
            for seed in 0..6u64 {
                let mut r = rng(seed);
                let b = (seed % 6) as usize;
                let sizes = [SIZES[b]];
                let w = [random_resting(sizes[0], &mut r)];
                let (cam, d, truth) = render(&sizes, &w, k, noise);
                let t0 = std::time::Instant::now();
                let det = detect(&frame(&cam, &d), &sizes, &DetectConfig::default(), None).unwrap();
                let dt = t0.elapsed();
                match &det.assigned[0] {
                    Some(h) => {
                        let (et, er) = box_detect::symmetric_error(&h.pose, &truth[0], sizes[0]);
                        eprintln!("k{k} n{noise:?} s{seed}: {:.1} mm {:.2}° score {:.1} nh {} {:?}", et*1e3, er.to_degrees(), h.score, det.hypotheses[0].len(), dt);
                    }
                    None => eprintln!("k{k} n{noise:?} s{seed}: NONE nh {}", det.hypotheses[0].len()),
                }
            }
        }
    }
}

#[test]
fn one() {
    let seed: u64 = std::env::var("S").unwrap().parse().unwrap();
    let k: u32 = std::env::var("K").unwrap().parse().unwrap();
    let noise = std::env::var("N").ok().map(|v| v.parse().unwrap());
    let mut r = rng(seed);
    let b = (seed % 6) as usize;
    let sizes = [SIZES[b]];
    let w = [random_resting(sizes[0], &mut r)];
    let (cam, d, truth) = render(&sizes, &w, k, noise);
    eprintln!("truth {:?} size {:?}", truth[0].translation.vector.as_slice(), sizes[0]);
    let det = detect(&frame(&cam, &d), &sizes, &DetectConfig::default(), None).unwrap();
    eprintln!("{:?}", det.assigned[0]);
    use box_detect::Scorer;
    let sc = box_detect::DepthScorer::new(&frame(&cam, &d), &sizes).unwrap();
    eprintln!("truth score {}", sc.score(0, &truth[0]));
    let mut t2 = truth[0]; t2.translation.vector.y -= 0.01;
    eprintln!("truth-1cm y score {}", sc.score(0, &t2));
}
