//! Differential and behavioural tests of the filters against the Kalman
//! reference and against each other.

use cpf::*;
use nalgebra::{DMatrix, SymmetricEigen};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn equicorrelated(d: usize, rho: f64) -> DMatrix<f64> {
    let mut q = DMatrix::from_element(d, d, rho);
    for k in 0..d {
        q[(k, k)] = 1.0;
    }
    q
}

/// A simulated trajectory of the random walk and its observations.
fn simulate(
    model: &RandomWalkModel,
    d: usize,
    steps: usize,
    seed: u64,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = vec![0.0; d];
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for _ in 0..steps {
        x = model.sample_transition(&x, &mut rng);
        ys.push(model.sample_observation(&x, &mut rng));
        xs.push(x.clone());
    }
    (xs, ys)
}

#[test]
fn kalman_reaches_closed_form_steady_state() {
    for (d, rho) in [(1, 0.0), (3, 0.5), (5, -0.2), (4, 0.9)] {
        let q = equicorrelated(d, rho);
        let mut kf = KalmanFilter::new(nalgebra::DVector::zeros(d), DMatrix::zeros(d, d)).unwrap();
        let y = vec![0.0; d];
        for _ in 0..200 {
            kf.step_random_walk(&q, &y).unwrap();
        }
        // P shares Q's eigenvectors; per eigenvalue λ of Q, p = (−1 + √(1+4λ))/2.
        let lq = SymmetricEigen::new(q.clone()).eigenvalues;
        let lp = SymmetricEigen::new(kf.cov.clone()).eigenvalues;
        let mut expect: Vec<f64> = lq
            .iter()
            .map(|l| (-1.0 + (1.0 + 4.0 * l).sqrt()) / 2.0)
            .collect();
        let mut got: Vec<f64> = lp.iter().copied().collect();
        expect.sort_by(f64::total_cmp);
        got.sort_by(f64::total_cmp);
        for (g, e) in got.iter().zip(&expect) {
            assert!(
                (g - e).abs() < 1e-9,
                "d={d} rho={rho}: {got:?} vs {expect:?}"
            );
        }
        // And P commutes with Q (same eigenvectors).
        let comm = &kf.cov * &q - &q * &kf.cov;
        assert!(comm.amax() < 1e-9);
    }
}

fn run_filter(
    d: usize,
    rho: f64,
    blocks: Blocks,
    mode: PartialLikelihood,
    n: usize,
    steps: usize,
) -> f64 {
    let model = RandomWalkModel::equicorrelated(d, rho, mode, &blocks).unwrap();
    let q = model.observation_cov().clone();
    let (_, ys) = simulate(&model, d, steps, 11);
    let config = FilterConfig::new(blocks)
        .with_seed(5)
        .with_resampling(Scheme::Systematic, Criterion::EssBelow(0.5));
    let mut f = CoordinateParticleFilter::from_states(config, vec![vec![0.0; d]; n]).unwrap();
    let mut kf = KalmanFilter::new(nalgebra::DVector::zeros(d), DMatrix::zeros(d, d)).unwrap();
    let (mut ss, mut count) = (0.0, 0.0);
    for y in &ys {
        f.step(&model, y).unwrap();
        kf.step_random_walk(&q, y).unwrap();
        let m = f.mean();
        for k in 0..d {
            ss += (m[k] - kf.mean[k]).powi(2) / kf.cov[(k, k)];
            count += 1.0;
        }
    }
    // RMS error of the posterior mean, in posterior standard deviations.
    (ss / count).sqrt()
}

#[test]
fn pf_and_both_cpfs_agree_with_kalman_mean() {
    let n = 20_000;
    for d in 1..=3 {
        for rho in [0.0, 0.6] {
            let pf = run_filter(
                d,
                rho,
                Blocks::single(d).unwrap(),
                PartialLikelihood::Dirac,
                n,
                15,
            );
            let exact = run_filter(
                d,
                rho,
                Blocks::per_coordinate(d).unwrap(),
                PartialLikelihood::Exact,
                n,
                15,
            );
            let approx = run_filter(
                d,
                rho,
                Blocks::per_coordinate(d).unwrap(),
                PartialLikelihood::Dirac,
                n,
                15,
            );
            // RMS error in posterior sds. Measured (seed 5/11, 5 trajectories):
            // ~0.02 (exact) to ~0.06 (Dirac, rho 0.6) at N = 20 000, falling
            // as 1/sqrt(N); a wrong weight or mean gives O(0.3) or more.
            for (name, e) in [("pf", pf), ("cpf_exact", exact), ("cpf_approx", approx)] {
                assert!(
                    e < 0.1,
                    "d={d} rho={rho} {name}: RMS error {e} posterior sds"
                );
            }
        }
    }
}

#[test]
fn cpf_without_resampling_gives_the_pf_weights() {
    let d = 4;
    let rho = 0.3;
    let n = 500;
    let single = Blocks::single(d).unwrap();
    let per = Blocks::per_coordinate(d).unwrap();
    let pf_model =
        RandomWalkModel::equicorrelated(d, rho, PartialLikelihood::Dirac, &single).unwrap();
    let (_, ys) = simulate(&pf_model, d, 10, 3);
    for mode in [PartialLikelihood::Dirac, PartialLikelihood::Exact] {
        let cpf_model = RandomWalkModel::equicorrelated(d, rho, mode, &per).unwrap();
        let never = |b: Blocks| {
            FilterConfig::new(b)
                .with_seed(9)
                .with_resampling(Scheme::Multinomial, Criterion::Never)
        };
        let mut pf =
            CoordinateParticleFilter::from_states(never(single.clone()), vec![vec![0.0; d]; n])
                .unwrap();
        let mut cpf =
            CoordinateParticleFilter::from_states(never(per.clone()), vec![vec![0.0; d]; n])
                .unwrap();
        for y in &ys {
            let rp = pf.step(&pf_model, y).unwrap();
            let rc = cpf.step(&cpf_model, y).unwrap();
            assert_eq!(rc.resample_count(), 0);
            // Same noise, so the very same particles.
            assert_eq!(pf.states(), cpf.states());
            for (a, b) in pf.log_weights().iter().zip(cpf.log_weights()) {
                assert!((a - b).abs() < 1e-9 * (1.0 + a.abs()), "{a} vs {b}");
            }
            // The per-block evidence factors telescope to the PF's.
            assert!((rp.log_evidence() - rc.log_evidence()).abs() < 1e-9);
        }
    }
}

fn deterministic_run(
    threads: usize,
    parallel_model: bool,
    seed: u64,
) -> (Vec<Vec<f64>>, Vec<f64>, f64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let d = 6;
        let blocks = Blocks::grouped(d, 2).unwrap();
        let model = RandomWalkModel::equicorrelated(d, 0.2, PartialLikelihood::Exact, &blocks)
            .unwrap()
            .with_parallel(parallel_model);
        let (_, ys) = simulate(&model, d, 8, 1);
        let config = FilterConfig::new(blocks)
            .with_seed(seed)
            .with_resampling(Scheme::Residual, Criterion::EssBelow(0.9));
        let mut f =
            CoordinateParticleFilter::from_states(config, vec![vec![0.0; d]; 3000]).unwrap();
        for y in &ys {
            f.step(&model, y).unwrap();
        }
        (
            f.states().to_vec(),
            f.log_weights().to_vec(),
            f.log_evidence(),
        )
    })
}

#[test]
fn same_seed_same_output_with_one_and_two_threads() {
    let a = deterministic_run(1, true, 77);
    let b = deterministic_run(2, true, 77);
    let c = deterministic_run(2, false, 77);
    assert_eq!(a, b);
    assert_eq!(a, c);
    // A different seed gives a different result (the comparison can fail).
    let other = deterministic_run(2, true, 78);
    assert_ne!(a.0, other.0);
}

/// A model whose log-likelihood is a fixed value (−∞ or NaN) for every
/// particle, or only for particles with an odd index.
struct Broken {
    value: f64,
    odd_only: bool,
}

impl Model for Broken {
    type State = Vec<f64>;
    type Aux = ();
    type Observation = ();
    fn noise_dim(&self) -> usize {
        2
    }
    fn propagate(&self, previous: &Vec<f64>, noise: &[f64]) -> Vec<f64> {
        previous.iter().zip(noise).map(|(a, b)| a + b).collect()
    }
    fn log_likelihoods(
        &self,
        _: &(),
        batch: Batch<'_, Vec<f64>, ()>,
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        for (i, o) in out.iter_mut().enumerate().take(batch.len()) {
            *o = if !self.odd_only || i % 2 == 1 {
                self.value
            } else {
                -1.0
            };
        }
        Ok(())
    }
}

#[test]
fn all_invalid_likelihoods_give_the_documented_behaviour() {
    for value in [f64::NEG_INFINITY, f64::NAN, f64::INFINITY] {
        // Default policy: a typed error, weights uniform, never NaN.
        let mut f = CoordinateParticleFilter::from_states(
            FilterConfig::per_coordinate(2).unwrap(),
            vec![vec![0.0; 2]; 10],
        )
        .unwrap();
        let err = f
            .step(
                &Broken {
                    value,
                    odd_only: false,
                },
                &(),
            )
            .unwrap_err();
        assert!(
            matches!(err, FilterError::AllWeightsZero { frame: 0, block: 0 }),
            "{err}"
        );
        assert!(f.weights().iter().all(|w| (w - 0.1).abs() < 1e-15));
        assert!(f.log_weights().iter().all(|w| w.is_finite()));

        // Reset policy: carries on, flags every block, weights uniform.
        let cfg = FilterConfig::per_coordinate(2)
            .unwrap()
            .with_degenerate(DegeneratePolicy::ResetUniform);
        let mut f = CoordinateParticleFilter::from_states(cfg, vec![vec![0.0; 2]; 10]).unwrap();
        for _ in 0..3 {
            let r = f
                .step(
                    &Broken {
                        value,
                        odd_only: false,
                    },
                    &(),
                )
                .unwrap();
            assert_eq!(r.degenerate_count(), 2);
            assert!(f.weights().iter().all(|w| (w - 0.1).abs() < 1e-15));
        }
        assert_eq!(f.log_evidence(), 0.0);

        // Invalid on half the particles: those get weight exactly zero.
        let cfg = FilterConfig::single_never();
        let mut f = CoordinateParticleFilter::from_states(cfg, vec![vec![0.0; 2]; 10]).unwrap();
        f.step(
            &Broken {
                value,
                odd_only: true,
            },
            &(),
        )
        .unwrap();
        for (i, w) in f.weights().iter().enumerate() {
            let expect = if i % 2 == 1 { 0.0 } else { 0.2 };
            assert!((w - expect).abs() < 1e-12, "particle {i}: {w}");
        }
    }
}

trait SingleNever {
    fn single_never() -> FilterConfig;
}
impl SingleNever for FilterConfig {
    fn single_never() -> FilterConfig {
        FilterConfig::bootstrap(2)
            .unwrap()
            .with_resampling(Scheme::Multinomial, Criterion::Never)
    }
}

#[test]
fn aux_travels_with_its_particle_and_end_frame_runs() {
    /// State = particle's birth index; aux = a copy of it plus a frame count.
    struct Tagged;
    impl Model for Tagged {
        type State = Vec<f64>;
        type Aux = (f64, u32);
        type Observation = ();
        fn noise_dim(&self) -> usize {
            1
        }
        fn propagate(&self, previous: &Vec<f64>, _noise: &[f64]) -> Vec<f64> {
            previous.clone()
        }
        fn log_likelihoods(
            &self,
            _: &(),
            batch: Batch<'_, Vec<f64>, (f64, u32)>,
            out: &mut [f64],
        ) -> Result<(), BoxError> {
            for (i, o) in out.iter_mut().enumerate() {
                assert_eq!(
                    batch.states[i][0], batch.aux[i].0,
                    "aux separated from its state"
                );
                *o = -batch.states[i][0]; // favour low tags
            }
            Ok(())
        }
        fn end_frame(
            &self,
            _: &(),
            _: &[Vec<f64>],
            aux: &mut [(f64, u32)],
        ) -> Result<(), BoxError> {
            for a in aux {
                a.1 += 1;
            }
            Ok(())
        }
    }
    let n = 50;
    let states: Vec<Vec<f64>> = (0..n).map(|i| vec![i as f64 / 10.0]).collect();
    let aux: Vec<(f64, u32)> = (0..n).map(|i| (i as f64 / 10.0, 0)).collect();
    let cfg = FilterConfig::bootstrap(1)
        .unwrap()
        .with_resampling(Scheme::Systematic, Criterion::Always);
    let mut f = CoordinateParticleFilter::new(cfg, states, aux).unwrap();
    for _ in 0..3 {
        let r = f.step(&Tagged, &()).unwrap();
        assert_eq!(r.resample_count(), 1);
    }
    for (s, a) in f.states().iter().zip(f.aux()) {
        assert_eq!(s[0], a.0);
        assert_eq!(a.1, 3);
    }
    // Resampling favoured low tags.
    let mean: f64 = f.states().iter().map(|s| s[0]).sum::<f64>() / n as f64;
    assert!(mean < 2.45 - 0.5, "mean tag {mean}");
}

#[test]
fn bad_configuration_is_rejected() {
    let b = Blocks::per_coordinate(3).unwrap();
    assert!(matches!(
        CoordinateParticleFilter::<Vec<f64>>::from_states(FilterConfig::new(b.clone()), vec![]),
        Err(FilterError::NoParticles)
    ));
    let cfg =
        FilterConfig::new(b.clone()).with_resampling(Scheme::Systematic, Criterion::EssBelow(1.5));
    assert!(CoordinateParticleFilter::<Vec<f64>>::from_states(cfg, vec![vec![0.0; 3]]).is_err());
    // Model dimension must match the blocks.
    let model = RandomWalkModel::equicorrelated(
        2,
        0.1,
        PartialLikelihood::Dirac,
        &Blocks::single(2).unwrap(),
    )
    .unwrap();
    let mut f =
        CoordinateParticleFilter::from_states(FilterConfig::new(b), vec![vec![0.0; 3]; 4]).unwrap();
    assert!(matches!(
        f.step(&model, &[0.0, 0.0][..]),
        Err(FilterError::DimensionMismatch(_))
    ));
    // Exact model built for other blocks is refused, not silently wrong.
    let exact = RandomWalkModel::equicorrelated(
        3,
        0.1,
        PartialLikelihood::Exact,
        &Blocks::grouped(3, 3).unwrap(),
    )
    .unwrap();
    assert!(matches!(
        f.step(&exact, &[0.0; 3][..]),
        Err(FilterError::Model(_))
    ));
    // Equicorrelated rho outside (−1/(D−1), 1).
    let b3 = Blocks::single(3).unwrap();
    assert!(RandomWalkModel::equicorrelated(3, -0.5, PartialLikelihood::Dirac, &b3).is_err());
    assert!(RandomWalkModel::equicorrelated(3, 1.0, PartialLikelihood::Dirac, &b3).is_err());
    assert!(RandomWalkModel::equicorrelated(3, -0.49, PartialLikelihood::Dirac, &b3).is_ok());
}

#[test]
fn dense_and_structured_models_score_alike() {
    let d = 5;
    let rho = 0.4;
    let blocks = Blocks::per_coordinate(d).unwrap();
    for mode in [PartialLikelihood::Dirac, PartialLikelihood::Exact] {
        let s = RandomWalkModel::equicorrelated(d, rho, mode, &blocks).unwrap();
        let dn = RandomWalkModel::new(equicorrelated(d, rho), mode, &blocks).unwrap();
        let (_, ys) = simulate(&s, d, 5, 2);
        let cfg = FilterConfig::new(blocks.clone()).with_seed(3);
        let mut f1 =
            CoordinateParticleFilter::from_states(cfg.clone(), vec![vec![0.0; d]; 200]).unwrap();
        let mut f2 = CoordinateParticleFilter::from_states(cfg, vec![vec![0.0; d]; 200]).unwrap();
        for y in &ys {
            f1.step(&s, y).unwrap();
            f2.step(&dn, y).unwrap();
        }
        let (m1, m2) = (f1.mean(), f2.mean());
        assert!((m1 - m2).amax() < 1e-9);
    }
}

/// A model that hides its inner model's `propagate_block` (so the filter
/// falls back to the default: a full re-propagation at every block).
struct FullPropagation(RandomWalkModel);

impl Model for FullPropagation {
    type State = Vec<f64>;
    type Aux = ();
    type Observation = [f64];

    fn noise_dim(&self) -> usize {
        self.0.noise_dim()
    }

    fn propagate(&self, previous: &Vec<f64>, noise: &[f64]) -> Vec<f64> {
        self.0.propagate(previous, noise)
    }

    fn log_likelihoods(
        &self,
        obs: &[f64],
        batch: Batch<'_, Vec<f64>, ()>,
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        self.0.log_likelihoods(obs, batch, out)
    }
}

/// One filter step on an observation; returns how many blocks resampled.
type StepFn<'a> = dyn Fn(&mut CoordinateParticleFilter<Vec<f64>, ()>, &[f64]) -> usize + 'a;

#[test]
fn block_propagation_gives_the_same_filter_as_full_propagation() {
    let d = 8;
    for blocks in [
        Blocks::per_coordinate(d).unwrap(),
        Blocks::grouped(d, 4).unwrap(),
    ] {
        let model =
            RandomWalkModel::equicorrelated(d, 0.3, PartialLikelihood::Dirac, &blocks).unwrap();
        let (_, ys) = simulate(&model, d, 6, 3);
        let run = |m: &StepFn<'_>| {
            let config = FilterConfig::new(blocks.clone())
                .with_seed(9)
                .with_resampling(Scheme::Systematic, Criterion::EssBelow(0.8));
            let mut f =
                CoordinateParticleFilter::from_states(config, vec![vec![0.0; d]; 200]).unwrap();
            // Resampling between blocks must happen, or the test would not
            // exercise the copied states.
            let resampled: usize = ys.iter().map(|y| m(&mut f, y)).sum();
            assert!(resampled > 0);
            (f.states().to_vec(), f.log_weights().to_vec())
        };
        let block = run(&|f, y| f.step(&model, y).unwrap().resample_count());
        let full_model = FullPropagation(model.clone());
        let full = run(&|f, y| f.step(&full_model, y).unwrap().resample_count());
        assert_eq!(block, full);
    }
}

#[test]
fn resampling_moves_kept_aux_and_clones_only_duplicates() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static CLONES: AtomicUsize = AtomicUsize::new(0);
    /// Aux that counts its copies (a stand-in for a large render cache).
    #[derive(Debug, PartialEq)]
    struct Counted(f64);
    impl Clone for Counted {
        fn clone(&self) -> Self {
            CLONES.fetch_add(1, Ordering::Relaxed);
            Counted(self.0)
        }
        fn clone_from(&mut self, src: &Self) {
            CLONES.fetch_add(1, Ordering::Relaxed);
            self.0 = src.0;
        }
    }
    struct Tagged;
    impl Model for Tagged {
        type State = Vec<f64>;
        type Aux = Counted;
        type Observation = ();
        fn noise_dim(&self) -> usize {
            1
        }
        fn propagate(&self, previous: &Vec<f64>, _noise: &[f64]) -> Vec<f64> {
            previous.clone()
        }
        fn log_likelihoods(
            &self,
            _: &(),
            batch: Batch<'_, Vec<f64>, Counted>,
            out: &mut [f64],
        ) -> Result<(), BoxError> {
            for (i, o) in out.iter_mut().enumerate() {
                assert_eq!(batch.states[i][0], batch.aux[i].0, "aux separated");
                *o = -3.0 * batch.states[i][0];
            }
            Ok(())
        }
    }
    let n = 40;
    let states: Vec<Vec<f64>> = (0..n).map(|i| vec![i as f64 / 10.0]).collect();
    let aux: Vec<Counted> = (0..n).map(|i| Counted(i as f64 / 10.0)).collect();
    // Multinomial resampling at every frame: some parents get several
    // children, some none.
    let cfg = FilterConfig::bootstrap(1)
        .unwrap()
        .with_resampling(Scheme::Multinomial, Criterion::Always)
        .with_seed(4);
    let mut f = CoordinateParticleFilter::new(cfg, states, aux).unwrap();
    let distinct = |f: &CoordinateParticleFilter<Vec<f64>, Counted>| {
        let mut tags: Vec<u64> = f.states().iter().map(|s| s[0].to_bits()).collect();
        tags.sort_unstable();
        tags.dedup();
        tags.len()
    };
    let mut duplicates = 0;
    for _ in 0..3 {
        CLONES.store(0, Ordering::Relaxed);
        let r = f.step(&Tagged, &()).unwrap();
        assert_eq!(r.resample_count(), 1);
        // Every particle of a step starts with a distinct tag (the previous
        // step's survivors are re-tagged below), so n − distinct tags is the
        // number of duplicates the resampling made: exactly the clones.
        let dups = n - distinct(&f);
        assert_eq!(CLONES.load(Ordering::Relaxed), dups);
        duplicates += dups;
        for (i, s) in f.states_mut().iter_mut().enumerate() {
            s[0] = i as f64 / 10.0;
        }
        for (i, a) in f.aux_mut().iter_mut().enumerate() {
            a.0 = i as f64 / 10.0;
        }
    }
    assert!(duplicates > 0, "the test never resampled a duplicate");
    for (s, a) in f.states().iter().zip(f.aux()) {
        assert_eq!(s[0], a.0);
    }
}

/// Without resampling the block order cannot matter: the same noise (keyed
/// by particle and coordinate) gives the same particles, and the weights
/// telescope to the full likelihood's whatever the order.
#[test]
fn every_block_order_without_resampling_gives_the_pf_weights() {
    let d = 5;
    let n = 300;
    let single = Blocks::single(d).unwrap();
    let per = Blocks::per_coordinate(d).unwrap();
    let model = RandomWalkModel::equicorrelated(d, 0.2, PartialLikelihood::Dirac, &single).unwrap();
    let (_, ys) = simulate(&model, d, 8, 5);
    let run = |blocks: Blocks, order: BlockOrder| {
        let cfg = FilterConfig::new(blocks)
            .with_seed(4)
            .with_order(order)
            .with_resampling(Scheme::Systematic, Criterion::Never);
        let mut f = CoordinateParticleFilter::from_states(cfg, vec![vec![0.0; d]; n]).unwrap();
        let mut ids = Vec::new();
        for y in &ys {
            let r = f.step(&model, y).unwrap();
            ids.push(r.blocks.iter().map(|b| b.id).collect::<Vec<_>>());
        }
        (f.states().to_vec(), f.log_weights().to_vec(), ids)
    };
    let (pf_states, pf_w, _) = run(single, BlockOrder::Fixed);
    let (_, _, fixed_ids) = run(per.clone(), BlockOrder::Fixed);
    assert!(fixed_ids.iter().all(|o| *o == (0..d).collect::<Vec<_>>()));
    for order in [BlockOrder::Random, BlockOrder::Auto] {
        let (states, w, ids) = run(per.clone(), order);
        assert_eq!(states, pf_states, "{order}");
        for (a, b) in pf_w.iter().zip(&w) {
            assert!(
                (a - b).abs() < 1e-9 * (1.0 + a.abs()),
                "{order}: {a} vs {b}"
            );
        }
        for o in &ids {
            let mut s = o.clone();
            s.sort_unstable();
            assert_eq!(s, (0..d).collect::<Vec<_>>(), "{order}: not a permutation");
        }
        if order == BlockOrder::Random {
            assert!(
                ids.iter().any(|o| *o != ids[0]),
                "random order never changed"
            );
        }
    }
}

/// With resampling the order changes the result, and `Auto` is as
/// deterministic as the rest: same seed, same output on 1 and 2 threads.
#[test]
fn reordered_filters_are_deterministic_and_differ_from_fixed() {
    let d = 6;
    let blocks = Blocks::per_coordinate(d).unwrap();
    let model = RandomWalkModel::equicorrelated(d, 0.0, PartialLikelihood::Dirac, &blocks).unwrap();
    let (_, ys) = simulate(&model, d, 10, 2);
    let run = |threads: usize, order: BlockOrder| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let cfg = FilterConfig::new(blocks.clone())
                .with_seed(11)
                .with_order(order)
                .with_resampling(Scheme::Systematic, Criterion::EssBelow(0.5));
            let mut f =
                CoordinateParticleFilter::from_states(cfg, vec![vec![0.0; d]; 1000]).unwrap();
            for y in &ys {
                f.step(&model, y).unwrap();
            }
            f.states().to_vec()
        })
    };
    let fixed = run(1, BlockOrder::Fixed);
    for order in [BlockOrder::Random, BlockOrder::Auto] {
        let a = run(1, order);
        assert_eq!(a, run(2, order), "{order}");
        assert_ne!(a, fixed, "{order} gave the fixed order's particles");
    }
}

/// The exact random-walk model integrates out the blocks not sampled yet
/// for the fixed order only: another order is a clear error, not a wrong
/// answer.
#[test]
fn exact_random_walk_refuses_another_order() {
    let d = 3;
    let blocks = Blocks::per_coordinate(d).unwrap();
    let model = RandomWalkModel::equicorrelated(d, 0.2, PartialLikelihood::Exact, &blocks).unwrap();
    let cfg = FilterConfig::new(blocks)
        .with_seed(1)
        .with_order(BlockOrder::Random);
    let mut f = CoordinateParticleFilter::from_states(cfg, vec![vec![0.0; d]; 10]).unwrap();
    let mut refused = false;
    for _ in 0..5 {
        if let Err(e) = f.step(&model, &[0.1, 0.2, 0.3][..]) {
            assert!(e.to_string().contains("other blocks"), "{e}");
            refused = true;
            break;
        }
    }
    assert!(refused);
}

#[test]
fn reweight_multiplies_and_renormalises() {
    let blocks = Blocks::per_coordinate(1).unwrap();
    let mut f: CoordinateParticleFilter<Vec<f64>> =
        CoordinateParticleFilter::from_states(FilterConfig::new(blocks), vec![vec![0.0]; 4])
            .unwrap();
    f.reweight(&[0.0, 2f64.ln(), f64::NEG_INFINITY, f64::NAN])
        .unwrap();
    let w = f.weights();
    assert!((w[0] - 1.0 / 3.0).abs() < 1e-12, "{w:?}");
    assert!((w[1] - 2.0 / 3.0).abs() < 1e-12, "{w:?}");
    assert_eq!((w[2], w[3]), (0.0, 0.0));
    assert!((f.log_weights()[1] - (2.0f64 / 3.0).ln()).abs() < 1e-12);
    assert!(f.reweight(&[0.0; 3]).is_err());
    // Nothing left: uniform again.
    f.reweight(&[f64::NEG_INFINITY; 4]).unwrap();
    assert!(f.weights().iter().all(|&w| (w - 0.25).abs() < 1e-12));
}
