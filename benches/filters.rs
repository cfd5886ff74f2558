//! Filter throughput: particle-steps per second of the bootstrap PF and the
//! per-coordinate CPF on the linear-Gaussian model at D = 10 and 50 with the
//! paper's budget of 2000 evaluations per step, and resampling throughput
//! per scheme. One "particle-step" = one particle propagated and scored once
//! (one likelihood evaluation); criterion reports them as elements/s.
//!
//! `cargo bench --bench filters -- --warm-up-time 1 --measurement-time 3`

use cpf::{
    Blocks, CoordinateParticleFilter, Criterion, FilterConfig, PartialLikelihood, RandomWalkModel,
    Scheme, equal_budget,
};
use criterion::{BenchmarkId, Criterion as Bench, Throughput, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn filters(c: &mut Bench) {
    let evals = 2000;
    let mut group = c.benchmark_group("filter_step");
    for d in [10usize, 50] {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for (name, blocks, mode) in [
            ("pf", Blocks::single(d).unwrap(), PartialLikelihood::Dirac),
            (
                "cpf_exact",
                Blocks::per_coordinate(d).unwrap(),
                PartialLikelihood::Exact,
            ),
            (
                "cpf_approx",
                Blocks::per_coordinate(d).unwrap(),
                PartialLikelihood::Dirac,
            ),
        ] {
            let model = RandomWalkModel::equicorrelated(d, 0.4, mode, &blocks).unwrap();
            let mut x = vec![0.0; d];
            let ys: Vec<Vec<f64>> = (0..100)
                .map(|_| {
                    x = model.sample_transition(&x, &mut rng);
                    model.sample_observation(&x, &mut rng)
                })
                .collect();
            let n = equal_budget(evals, &blocks).unwrap();
            let per_step = (n * blocks.len()) as u64;
            let config = FilterConfig::new(blocks)
                .with_seed(2)
                .with_resampling(Scheme::Multinomial, Criterion::KlAbove(2.0));
            for parallel in [false, true] {
                let mut f = CoordinateParticleFilter::from_states(
                    config.clone().with_parallel(parallel),
                    vec![vec![0.0; d]; n],
                )
                .unwrap();
                let mut t = 0;
                group.throughput(Throughput::Elements(per_step));
                let id = format!("{name}/{}", if parallel { "rayon" } else { "serial" });
                group.bench_function(BenchmarkId::new(id, d), |b| {
                    b.iter(|| {
                        f.step(&model, &ys[t % ys.len()]).unwrap();
                        t += 1;
                    })
                });
            }
        }
    }
    group.finish();
}

fn resampling(c: &mut Bench) {
    let n = 10_000;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let w: Vec<f64> = (0..n).map(|_| rng.random::<f64>().powi(4)).collect();
    let mut out = vec![0usize; n];
    let mut group = c.benchmark_group("resample");
    group.throughput(Throughput::Elements(n as u64));
    for scheme in Scheme::ALL {
        group.bench_function(BenchmarkId::new(scheme.name(), n), |b| {
            b.iter(|| scheme.resample(std::hint::black_box(&w), &mut rng, &mut out))
        });
    }
    group.finish();
}

criterion_group!(benches, filters, resampling);
criterion_main!(benches);
