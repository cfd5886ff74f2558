//! The paper's linear-Gaussian study ("Application to a Linear Gaussian
//! System"): `x_t = x_{t−1} + v_t, v ~ N(0, I_D)`, `y_t ~ N(x_t, Q)`,
//! `Q = (1−ρ)I + ρ11ᵀ`, tracked by the Kalman filter (the optimum), the
//! bootstrap PF, and the CPF with per-coordinate blocks and exact or Dirac
//! partial likelihoods, all at an equal budget of likelihood evaluations.
//!
//! Start with [`LgConfig::default`] (the paper's grid), [`run`] and
//! [`write_outputs`]. The trajectory starts at `x_0 = 0`, known to every
//! filter. Error per step = RMS over dimensions of (posterior mean − true
//! state); per (D, ρ) cell the mean and std over all steps and runs;
//! `P(err_CPF < err_PF) = Φ((μ_pf − μ_cpf)/√(σ_pf² + σ_cpf²))`.
//!
//! [`run`] computes in memory. [`run_in`] keeps a resumable cell store in an
//! output directory, as the box experiment does: every finished trajectory
//! (D, ρ, run) is written atomically to `DIR/cells/d<D>_rho<ρ>_run<r>.csv`
//! ([`CELL_HEADER`]: each filter's error at every step, at full precision,
//! so that a summary assembled from the files is exactly the one computed in
//! memory) and skipped when the same configuration (recorded in
//! `DIR/params.ron`) is run again. The trajectories are numbered in grid
//! order, `i = (D index · len(ρ) + ρ index) · runs + run`; shard `K/N`
//! ([`Mode::Shard`]) computes the missing ones with `i mod N = K − 1` and
//! writes no summary; [`Mode::Merge`] computes nothing and writes the
//! summary from the cells present, or fails with [`LgError::Incomplete`]
//! (writing nothing) when some are missing. Shards may write into one
//! directory at the same time. [`run_in`] is [`experiments::run`] over
//! [`LgExperiment`].

use std::path::{Path, PathBuf};

use cpf::{
    Blocks, CoordinateParticleFilter, Criterion, FilterConfig, FilterError, KalmanFilter,
    PartialLikelihood, RandomWalkModel, Scheme, equal_budget,
};
use indicatif::ProgressBar;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::csv_io;
use crate::experiments::shard::{Mode, ShardError};
use crate::experiments::store::{self, Record, Store, StoreError};
use crate::experiments::{self, Experiment, Incomplete};
use crate::plot::{self, Heatmap, LinePlot, PlotError, Series};
use crate::rows::LgStepRow;

/// What can go wrong in the study.
#[derive(Debug, thiserror::Error)]
pub enum LgError {
    /// A configuration value out of its domain; `field` is the config field
    /// (the CLI flag of the same name).
    #[error("{field}: {message}")]
    Invalid {
        /// Field (flag) name, e.g. `dims`.
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// A filter failed (should not happen for a validated config).
    #[error("filter: {0}")]
    Filter(#[from] FilterError),
    /// Drawing a plot failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The store (`params.ron`, `cells/`) or one of its files: other
    /// parameters, an unreadable record or cell, or an I/O error.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// `--shard` / `--merge` misused (a bad value, or with `--force`).
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// A merge found trajectories missing: nothing was written.
    #[error(transparent)]
    Incomplete(#[from] Incomplete),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> LgError + '_ {
    move |source| store::io_err(path)(source).into()
}

/// The study's grid and budget.
#[derive(Debug, Clone, PartialEq)]
pub struct LgConfig {
    /// State dimensions D.
    pub dims: Vec<usize>,
    /// Correlations ρ of the observation noise.
    pub rhos: Vec<f64>,
    /// Independent trajectories per (D, ρ) cell.
    pub runs: usize,
    /// Time steps per trajectory.
    pub steps: usize,
    /// Likelihood evaluations per time step (equal budget).
    pub evals: usize,
    /// Seed of every random draw.
    pub seed: u64,
    /// Resampling scheme of the PF and both CPFs.
    pub scheme: Scheme,
    /// When the PF and both CPFs resample.
    pub criterion: Criterion,
}

impl Default for LgConfig {
    /// The paper's grid: D ∈ {1,2,3,5,10,20,50}, ρ ∈ {0, 0.1, …, 0.9},
    /// 10 runs of 100 steps, 2000 evaluations per step, seed 0, the authors'
    /// resampling (multinomial when KL(w ‖ uniform) > 2).
    fn default() -> Self {
        Self {
            dims: vec![1, 2, 3, 5, 10, 20, 50],
            rhos: (0..10).map(|k| k as f64 / 10.0).collect(),
            runs: 10,
            steps: 100,
            evals: 2000,
            seed: 0,
            scheme: Scheme::Multinomial,
            criterion: Criterion::KlAbove(2.0),
        }
    }
}

impl LgConfig {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), LgError> {
        let bad = |field, message: String| Err(LgError::Invalid { field, message });
        if self.dims.is_empty() {
            return bad("dims", "the list is empty".into());
        }
        if self.dims.contains(&0) {
            return bad("dims", "dimensions must be at least 1".into());
        }
        if self.rhos.is_empty() {
            return bad("rhos", "the list is empty".into());
        }
        if let Some(r) = self.rhos.iter().find(|r| !r.is_finite()) {
            return bad("rhos", format!("{r} is not a finite number"));
        }
        if self.runs == 0 {
            return bad("runs", "must be at least 1".into());
        }
        if self.steps == 0 {
            return bad("steps", "must be at least 1".into());
        }
        if let Err(e) = self.criterion.validate() {
            return bad("resample-when", e.to_string());
        }
        let max_d = self.dims.iter().copied().max().unwrap_or(1);
        if self.evals < max_d {
            return bad(
                "evals",
                format!(
                    "{} evaluations per step is fewer than the {max_d} blocks of the CPF at D = {max_d}",
                    self.evals
                ),
            );
        }
        for &rho in &self.rhos {
            for &d in &self.dims {
                let lower = if d > 1 {
                    -1.0 / (d as f64 - 1.0)
                } else {
                    f64::NEG_INFINITY
                };
                if !(rho > lower && rho < 1.0) {
                    return bad(
                        "rhos",
                        format!(
                            "rho = {rho} makes Q = (1-rho)I + rho*11^T not positive definite at D = {d} (need {} < rho < 1)",
                            if d > 1 {
                                format!("{lower:.4}")
                            } else {
                                "-inf".into()
                            }
                        ),
                    );
                }
            }
        }
        Ok(())
    }
}

/// The four filters of the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FilterKind {
    /// The Kalman filter (exact posterior).
    Kalman,
    /// Bootstrap particle filter with `evals` particles.
    Pf,
    /// CPF, per-coordinate blocks, unsampled coordinates integrated out.
    CpfExact,
    /// CPF, per-coordinate blocks, Dirac (zero) unsampled coordinates.
    CpfApprox,
}

impl FilterKind {
    /// Every filter, in output order.
    pub const ALL: [FilterKind; 4] = [
        FilterKind::Kalman,
        FilterKind::Pf,
        FilterKind::CpfExact,
        FilterKind::CpfApprox,
    ];

    /// Name in the CSV files: `kalman`, `pf`, `cpf_exact`, `cpf_approx`.
    pub fn name(self) -> &'static str {
        match self {
            FilterKind::Kalman => "kalman",
            FilterKind::Pf => "pf",
            FilterKind::CpfExact => "cpf_exact",
            FilterKind::CpfApprox => "cpf_approx",
        }
    }
}

/// Mean and standard deviation of the per-step RMS error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Mean over steps and runs.
    pub mean: f64,
    /// Sample standard deviation over steps and runs.
    pub std: f64,
}

impl ErrorStats {
    /// A point of a [`plot::trans_rot_plot`] line with no data: no mean, no
    /// error bar.
    pub const MISSING: [(f64, f64); 2] = [(f64::NAN, 0.0); 2];

    /// A point of a [`plot::trans_rot_plot`] line: the translation and
    /// rotation (mean, std).
    pub fn pair(trans: ErrorStats, rot: ErrorStats) -> [(f64, f64); 2] {
        [(trans.mean, trans.std), (rot.mean, rot.std)]
    }
}

/// The results of one (D, ρ) cell.
#[derive(Debug, Clone, PartialEq)]
pub struct CellResult {
    /// State dimension.
    pub dim: usize,
    /// Observation correlation.
    pub rho: f64,
    /// Error statistics per filter, in [`FilterKind::ALL`] order.
    pub stats: [ErrorStats; 4],
    /// P(err_cpf_exact < err_pf).
    pub p_exact: f64,
    /// P(err_cpf_approx < err_pf).
    pub p_approx: f64,
}

impl CellResult {
    /// The statistics of one filter.
    pub fn stats_of(&self, kind: FilterKind) -> ErrorStats {
        self.stats[FilterKind::ALL.iter().position(|&k| k == kind).unwrap_or(0)]
    }
}

/// Everything the study produced.
#[derive(Debug, Clone, PartialEq)]
pub struct LgResults {
    /// The configuration that produced it.
    pub config: LgConfig,
    /// One entry per (D, ρ), dims outer, rhos inner, in config order.
    pub cells: Vec<CellResult>,
}

impl LgResults {
    /// The cell of dimension `dim` and correlation `rho`, if in the grid.
    pub fn cell(&self, dim: usize, rho: f64) -> Option<&CellResult> {
        self.cells.iter().find(|c| c.dim == dim && c.rho == rho)
    }
}

/// The standard normal CDF Φ, via erfc (Numerical Recipes' Chebyshev fit,
/// relative error < 1.2e-7).
pub fn normal_cdf(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let erfc = t * poly.exp();
    if x >= 0.0 {
        1.0 - 0.5 * erfc
    } else {
        0.5 * erfc
    }
}

/// The paper's `P(err_a < err_b) = Φ((μ_b − μ_a)/√(σ_a² + σ_b²))`.
pub fn p_better(a: ErrorStats, b: ErrorStats) -> f64 {
    let s = (a.std * a.std + b.std * b.std).sqrt();
    if s > 0.0 {
        normal_cdf((b.mean - a.mean) / s)
    } else if a.mean < b.mean {
        1.0
    } else if a.mean > b.mean {
        0.0
    } else {
        0.5
    }
}

fn rms_error(mean: &[f64], truth: &[f64]) -> f64 {
    let s: f64 = mean.iter().zip(truth).map(|(m, x)| (m - x).powi(2)).sum();
    (s / truth.len() as f64).sqrt()
}

fn stream_seed(seed: u64, dim: usize, rho: f64, run: usize, what: u64) -> u64 {
    let mut h = cpf::rng::hash2(seed, dim as u64);
    h = cpf::rng::hash2(h, rho.to_bits());
    h = cpf::rng::hash2(h, run as u64);
    cpf::rng::hash2(h, what)
}

/// Runs one trajectory of one cell; returns the per-step errors of each
/// filter (in [`FilterKind::ALL`] order).
fn run_one(cfg: &LgConfig, dim: usize, rho: f64, run: usize) -> Result<[Vec<f64>; 4], LgError> {
    let single = Blocks::single(dim)?;
    let per = Blocks::per_coordinate(dim)?;
    let dirac = RandomWalkModel::equicorrelated(dim, rho, PartialLikelihood::Dirac, &per)?;
    let exact = RandomWalkModel::equicorrelated(dim, rho, PartialLikelihood::Exact, &per)?;
    let q: DMatrix<f64> = dirac.observation_cov().clone();
    // By default the authors' resampling: multinomial when KL(w‖uniform) > 2.
    let config = |blocks: Blocks, what: u64| {
        FilterConfig::new(blocks)
            .with_seed(stream_seed(cfg.seed, dim, rho, run, what))
            .with_resampling(cfg.scheme, cfg.criterion)
            .with_parallel(false)
    };
    let n_pf = equal_budget(cfg.evals, &single)?;
    let n_cpf = equal_budget(cfg.evals, &per)?;
    let x0 = vec![0.0; dim];
    let mut pf = CoordinateParticleFilter::from_states(config(single, 1), vec![x0.clone(); n_pf])?;
    let mut cpf_exact =
        CoordinateParticleFilter::from_states(config(per.clone(), 2), vec![x0.clone(); n_cpf])?;
    let mut cpf_approx =
        CoordinateParticleFilter::from_states(config(per, 3), vec![x0.clone(); n_cpf])?;
    let mut kf = KalmanFilter::new(DVector::zeros(dim), DMatrix::zeros(dim, dim))?;
    let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(cfg.seed, dim, rho, run, 0));
    let mut x = x0;
    let mut errors: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(cfg.steps));
    for _ in 0..cfg.steps {
        x = dirac.sample_transition(&x, &mut rng);
        let y = dirac.sample_observation(&x, &mut rng);
        kf.step_random_walk(&q, &y)?;
        pf.step(&dirac, &y)?;
        cpf_exact.step(&exact, &y)?;
        cpf_approx.step(&dirac, &y)?;
        errors[0].push(rms_error(kf.mean.as_slice(), &x));
        errors[1].push(rms_error(pf.mean().as_slice(), &x));
        errors[2].push(rms_error(cpf_exact.mean().as_slice(), &x));
        errors[3].push(rms_error(cpf_approx.mean().as_slice(), &x));
    }
    Ok(errors)
}

pub(crate) fn stats(values: &[f64]) -> ErrorStats {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = if values.len() > 1 {
        values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    ErrorStats {
        mean,
        std: var.sqrt(),
    }
}

/// One trajectory of the grid: (dim index, rho index, run).
pub type Job = (usize, usize, usize);

/// The per-step errors of one trajectory, per filter in [`FilterKind::ALL`]
/// order.
pub type Trajectory = [Vec<f64>; 4];

/// The index of a trajectory in grid order (see the module docs), which
/// decides the shard that owns it.
pub fn cell_index(cfg: &LgConfig, dim_index: usize, rho_index: usize, run: usize) -> usize {
    (dim_index * cfg.rhos.len() + rho_index) * cfg.runs + run
}

/// Every trajectory of the grid, in grid order.
fn all_jobs(cfg: &LgConfig) -> Vec<Job> {
    let mut jobs = Vec::with_capacity(cfg.dims.len() * cfg.rhos.len() * cfg.runs);
    for di in 0..cfg.dims.len() {
        for ri in 0..cfg.rhos.len() {
            for run in 0..cfg.runs {
                jobs.push((di, ri, run));
            }
        }
    }
    jobs
}

/// Runs `jobs` in parallel with rayon, largest dimensions first (for load
/// balance), handing each trajectory to `each`; returns their results keyed
/// by [`cell_index`].
fn compute<T: Send>(
    cfg: &LgConfig,
    mut jobs: Vec<Job>,
    each: &(dyn Fn(Job, Trajectory) -> Result<T, LgError> + Sync),
) -> Result<Vec<(usize, T)>, LgError> {
    jobs.sort_by_key(|&(di, ri, run)| (std::cmp::Reverse(cfg.dims[di]), di, ri, run));
    jobs.par_iter()
        .with_max_len(1)
        .map(|&(di, ri, run)| {
            let e = run_one(cfg, cfg.dims[di], cfg.rhos[ri], run)?;
            Ok((cell_index(cfg, di, ri, run), each((di, ri, run), e)?))
        })
        .collect()
}

/// The results from every trajectory, indexed by [`cell_index`]: per (D, ρ)
/// the statistics over all steps of its runs, taken in run order.
fn aggregate(cfg: &LgConfig, trajectories: &[Trajectory]) -> LgResults {
    let mut cells = Vec::with_capacity(cfg.dims.len() * cfg.rhos.len());
    for (di, &dim) in cfg.dims.iter().enumerate() {
        for (ri, &rho) in cfg.rhos.iter().enumerate() {
            let first = cell_index(cfg, di, ri, 0);
            let runs = &trajectories[first..first + cfg.runs];
            let st: [ErrorStats; 4] = std::array::from_fn(|k| {
                let all: Vec<f64> = runs.iter().flat_map(|t| t[k].iter().copied()).collect();
                stats(&all)
            });
            cells.push(CellResult {
                dim,
                rho,
                stats: st,
                p_exact: p_better(st[2], st[1]),
                p_approx: p_better(st[3], st[1]),
            });
        }
    }
    LgResults {
        config: cfg.clone(),
        cells,
    }
}

/// Runs the whole grid in memory, in parallel over (cell, run) pairs with
/// rayon; `progress` is called once per finished trajectory (`cells × runs`
/// calls). The result depends only on the config, not on the thread count,
/// and equals that of [`run_in`].
pub fn run(cfg: &LgConfig, progress: &(dyn Fn() + Sync)) -> Result<LgResults, LgError> {
    cfg.validate()?;
    let mut slots: Vec<Option<Trajectory>> = vec![None; cfg.dims.len() * cfg.rhos.len() * cfg.runs];
    let done = compute(cfg, all_jobs(cfg), &|_, e| {
        progress();
        Ok(e)
    })?;
    for (i, e) in done {
        slots[i] = Some(e);
    }
    let trajectories: Vec<Trajectory> = slots.into_iter().flatten().collect();
    Ok(aggregate(cfg, &trajectories))
}

/// The header of every cell file: one row per time step of one trajectory,
/// with each filter's RMS error as Rust prints an `f64` (the shortest text
/// that reads back to the same number).
pub const CELL_HEADER: &str = "dim,rho,run,step,kalman,pf,cpf_exact,cpf_approx";

/// The name of the parameter record inside the output directory.
pub use crate::experiments::store::PARAMS_FILE;

/// The file name of a cell under `DIR/cells/`: `d<D>_rho<ρ>_run<r>.csv`,
/// ρ as Rust prints it (`0`, `0.5`, `-0.1`).
pub fn cell_file_name(dim: usize, rho: f64, run: usize) -> String {
    format!("d{dim}_rho{rho}_run{run}.csv")
}

/// The contents of the cell file of one trajectory.
fn cell_bytes(dim: usize, rho: f64, run: usize, e: &Trajectory) -> Result<Vec<u8>, csv::Error> {
    csv_io::to_csv((0..e[0].len()).map(|step| LgStepRow {
        dim,
        rho,
        run,
        step,
        kalman: e[0][step],
        pf: e[1][step],
        cpf_exact: e[2][step],
        cpf_approx: e[3][step],
    }))
}

/// Parses the contents of a cell file (`bytes`, read from `path`) of the
/// trajectory `(dim, rho, run)` of `steps` steps: the header, then one row
/// per step, in order, with finite errors ≥ 0.
fn parse_cell(
    path: &Path,
    bytes: &[u8],
    steps: usize,
    (dim, rho, run): (usize, f64, usize),
) -> Result<Trajectory, LgError> {
    let bad = |reason: String, source: Option<csv::Error>| -> LgError {
        StoreError::Cell {
            path: path.to_path_buf(),
            reason,
            source,
        }
        .into()
    };
    let mut reader = store::cell_reader(path, bytes, CELL_HEADER)?;
    let mut e: Trajectory = std::array::from_fn(|_| Vec::with_capacity(steps));
    for (k, row) in reader.deserialize::<LgStepRow>().enumerate() {
        let row = row.map_err(|err| bad(err.to_string(), Some(err)))?;
        if (row.dim, row.rho.to_bits(), row.run, row.step) != (dim, rho.to_bits(), run, k) {
            return Err(bad(
                format!(
                    "row {} holds (dim {}, rho {}, run {}, step {}), not (dim {dim}, rho {rho}, run {run}, step {k})",
                    k + 1,
                    row.dim,
                    row.rho,
                    row.run,
                    row.step
                ),
                None,
            ));
        }
        let values = [row.kalman, row.pf, row.cpf_exact, row.cpf_approx];
        if !values.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(bad(
                format!("row {}: an error is not a finite number >= 0", k + 1),
                None,
            ));
        }
        for (acc, v) in e.iter_mut().zip(values) {
            acc.push(v);
        }
    }
    if e[0].len() != steps {
        return Err(bad(format!("has {} steps, not {steps}", e[0].len()), None));
    }
    Ok(e)
}

/// The on-disk form of the parameters (`DIR/params.ron`): every field of
/// [`LgConfig`], the scheme and criterion as their flag values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamsFile {
    dims: Vec<usize>,
    rhos: Vec<f64>,
    runs: usize,
    steps: usize,
    evals: usize,
    seed: u64,
    scheme: String,
    resample_when: String,
}

impl ParamsFile {
    fn of(cfg: &LgConfig) -> Self {
        ParamsFile {
            dims: cfg.dims.clone(),
            rhos: cfg.rhos.clone(),
            runs: cfg.runs,
            steps: cfg.steps,
            evals: cfg.evals,
            seed: cfg.seed,
            scheme: cfg.scheme.to_string(),
            resample_when: cfg.criterion.to_string(),
        }
    }
}

impl Record for ParamsFile {
    fn fields(&self) -> Vec<(&'static str, String)> {
        vec![
            ("dims", store::list(&self.dims)),
            ("rhos", store::list(&self.rhos)),
            ("runs", self.runs.to_string()),
            ("steps", self.steps.to_string()),
            ("evals", self.evals.to_string()),
            ("seed", self.seed.to_string()),
            ("scheme", self.scheme.clone()),
            ("resample-when", self.resample_when.clone()),
        ]
    }
}

/// The store in `out`: `params.ron`, the leftover `cells/` and the
/// summaries.
fn store_in(out: &Path) -> Store<'_> {
    Store {
        dir: out,
        experiment: "linear-gaussian",
        leftovers: &["cells"],
        outputs: &OUTPUT_FILES,
    }
}

/// What [`run_in`] did.
#[derive(Debug, Clone)]
pub struct LgOutcome {
    /// The results (`None` for a shard, which writes no summary).
    pub results: Option<LgResults>,
    /// Trajectories computed in this call.
    pub computed: usize,
    /// Trajectories read back from `DIR/cells/` (finished earlier).
    pub skipped: usize,
    /// Missing trajectories left to the other shards (0 unless a shard).
    pub left_to_others: usize,
    /// The files written by [`write_outputs`] (none for a shard).
    pub written: Vec<PathBuf>,
}

/// The study as an [`Experiment`]: one cell per trajectory (D, ρ, run),
/// computed in parallel, largest dimensions first.
#[derive(Debug)]
pub struct LgExperiment {
    cfg: LgConfig,
}

impl LgExperiment {
    /// The experiment of `cfg` (validated).
    pub fn new(cfg: LgConfig) -> Result<LgExperiment, LgError> {
        cfg.validate()?;
        Ok(LgExperiment { cfg })
    }

    /// (D, ρ, run) of a trajectory.
    fn id(&self, &(di, ri, run): &Job) -> (usize, f64, usize) {
        (self.cfg.dims[di], self.cfg.rhos[ri], run)
    }
}

impl Experiment for LgExperiment {
    type Params = ParamsFile;
    type Key = Job;
    type Cell = Trajectory;
    type Summary = (LgResults, Vec<PathBuf>);
    type Error = LgError;

    const UNIT: &'static str = "trajectories";
    const PARALLEL: bool = true;

    fn store<'a>(&'a self, out: &'a Path) -> Store<'a> {
        store_in(out)
    }

    fn params(&self) -> ParamsFile {
        ParamsFile::of(&self.cfg)
    }

    fn cells(&self) -> Vec<Job> {
        all_jobs(&self.cfg)
    }

    fn cell_path(&self, out: &Path, job: &Job) -> PathBuf {
        let (d, rho, run) = self.id(job);
        out.join("cells").join(cell_file_name(d, rho, run))
    }

    fn decode(&self, path: &Path, bytes: &[u8], job: &Job) -> Result<Trajectory, LgError> {
        parse_cell(path, bytes, self.cfg.steps, self.id(job))
    }

    fn encode(&self, path: &Path, job: &Job, e: &Trajectory) -> Result<Vec<u8>, LgError> {
        let (d, rho, run) = self.id(job);
        cell_bytes(d, rho, run, e).map_err(|err| {
            StoreError::Cell {
                path: path.to_path_buf(),
                reason: err.to_string(),
                source: Some(err),
            }
            .into()
        })
    }

    fn compute(&self, _: &Path, job: &Job, progress: &ProgressBar) -> Result<Trajectory, LgError> {
        let (d, rho, run) = self.id(job);
        let e = run_one(&self.cfg, d, rho, run)?;
        progress.inc(1);
        Ok(e)
    }

    fn summarise(
        &self,
        out: &Path,
        trajectories: &[Trajectory],
    ) -> Result<(LgResults, Vec<PathBuf>), LgError> {
        let results = aggregate(&self.cfg, trajectories);
        let written = write_outputs(&results, out)?;
        Ok((results, written))
    }

    /// Largest dimensions first, for load balance.
    fn schedule(&self, keys: &[Job], todo: &mut [usize], _: Mode) {
        todo.sort_by_key(|&i| (std::cmp::Reverse(self.cfg.dims[keys[i].0]), i));
    }
}

/// Runs the grid into the cell store `out` as `mode` asks (see the module
/// docs and [`experiments::run`]), resuming an earlier run with the same
/// configuration, and (unless a shard) writes the outputs
/// ([`write_outputs`]), byte for byte those of [`run`]. `progress` counts
/// the trajectories this call computes (its length is set here). `force`
/// is refused with a shard and with a merge.
pub fn run_in(
    cfg: &LgConfig,
    out: &Path,
    mode: Mode,
    force: bool,
    progress: &ProgressBar,
) -> Result<LgOutcome, LgError> {
    let exp = LgExperiment::new(cfg.clone())?;
    let outcome = experiments::run(&exp, out, mode, force, progress)?;
    let (results, written) = outcome.summary.unzip();
    Ok(LgOutcome {
        results,
        computed: outcome.computed,
        skipped: outcome.skipped,
        left_to_others: outcome.left_to_others,
        written: written.unwrap_or_default(),
    })
}

/// One row of `summary.csv` ([`crate::rows`]).
pub use crate::rows::LgSummaryRow as SummaryRow;

/// The rows of `summary.csv`: one per cell and filter.
pub fn summary_rows(results: &LgResults) -> Vec<SummaryRow> {
    results
        .cells
        .iter()
        .flat_map(|c| {
            FilterKind::ALL
                .iter()
                .zip(&c.stats)
                .map(|(k, st)| SummaryRow {
                    dim: c.dim,
                    rho: c.rho,
                    filter: k.name(),
                    rmse_mean: st.mean,
                    rmse_std: st.std,
                })
        })
        .collect()
}

/// One row of `p_better.csv` ([`crate::rows`]).
pub use crate::rows::PBetterRow;

/// The rows of `p_better.csv`: one per cell.
pub fn p_better_rows(results: &LgResults) -> Vec<PBetterRow> {
    results
        .cells
        .iter()
        .map(|c| PBetterRow {
            dim: c.dim,
            rho: c.rho,
            exact: c.p_exact,
            approx: c.p_approx,
        })
        .collect()
}

/// Writes `rows` as CSV to `dir/name` atomically; returns the path.
fn write_csv<R: Serialize>(dir: &Path, name: &str, rows: Vec<R>) -> Result<PathBuf, LgError> {
    let path = dir.join(name);
    match csv_io::write_csv(&path, rows) {
        Ok(()) => Ok(path),
        Err(source) => Err(io_err(&path)(source)),
    }
}

/// The files [`write_outputs`] writes, relative to the output directory.
pub const OUTPUT_FILES: [&str; 6] = [
    "summary.csv",
    "p_better.csv",
    "heatmap_exact.png",
    "heatmap_approx.png",
    "error_vs_rho_d5.png",
    "error_vs_dim_rho0.4.png",
];

/// Writes the CSVs and plots into `dir` (created if missing). The two line
/// plots are drawn when the grid holds D = 5 (resp. ρ = 0.4) and at least two
/// points along the other axis; otherwise they are skipped. Returns the
/// files written.
pub fn write_outputs(results: &LgResults, dir: &Path) -> Result<Vec<PathBuf>, LgError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut written = Vec::new();
    written.push(write_csv(dir, "summary.csv", summary_rows(results))?);
    written.push(write_csv(dir, "p_better.csv", p_better_rows(results))?);
    let cfg = &results.config;
    for (name, pick, label) in [
        ("heatmap_exact.png", 0, "exact"),
        ("heatmap_approx.png", 1, "Dirac approximation"),
    ] {
        let values: Vec<Vec<f64>> = cfg
            .dims
            .iter()
            .map(|&d| {
                cfg.rhos
                    .iter()
                    .map(|&r| {
                        results
                            .cell(d, r)
                            .map_or(f64::NAN, |c| if pick == 0 { c.p_exact } else { c.p_approx })
                    })
                    .collect()
            })
            .collect();
        let hm = Heatmap {
            title: format!("P(err CPF < err PF), CPF {label}"),
            x_label: "correlation rho".into(),
            y_label: "dimension D".into(),
            x_ticks: cfg.rhos.iter().map(|r| format!("{r}")).collect(),
            y_ticks: cfg.dims.iter().map(|d| d.to_string()).collect(),
            values,
            range: (0.0, 1.0),
            scale_label: "P(CPF better)".into(),
            decimals: 2,
            log_colours: false,
        };
        let path = dir.join(name);
        plot::heatmap(&path, &hm, (820, 560))?;
        written.push(path);
    }
    let series_over = |cells: &[&CellResult]| -> Vec<Series> {
        FilterKind::ALL
            .iter()
            .map(|&k| Series {
                name: k.name().into(),
                mean: cells.iter().map(|c| c.stats_of(k).mean).collect(),
                std: Some(cells.iter().map(|c| c.stats_of(k).std).collect()),
            })
            .collect()
    };
    let d5: Vec<&CellResult> = results.cells.iter().filter(|c| c.dim == 5).collect();
    if d5.len() >= 2 {
        let plot = LinePlot {
            title: "RMS error vs correlation, D = 5".into(),
            x_label: "correlation rho".into(),
            y_label: "RMS error (mean ± std)".into(),
            x: d5.iter().map(|c| c.rho).collect(),
            log_x: false,
            series: series_over(&d5),
        };
        let path = dir.join("error_vs_rho_d5.png");
        plot::line_plot(&path, &plot, (820, 560))?;
        written.push(path);
    }
    let r04: Vec<&CellResult> = results
        .cells
        .iter()
        .filter(|c| (c.rho - 0.4).abs() < 1e-12)
        .collect();
    if r04.len() >= 2 {
        let plot = LinePlot {
            title: "RMS error vs dimension, rho = 0.4".into(),
            x_label: "dimension D (log scale)".into(),
            y_label: "RMS error (mean ± std)".into(),
            x: r04.iter().map(|c| c.dim as f64).collect(),
            log_x: true,
            series: series_over(&r04),
        };
        let path = dir.join("error_vs_dim_rho0.4.png");
        plot::line_plot(&path, &plot, (820, 560))?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_cdf_known_values() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_cdf(1.0) - 0.841_344_746).abs() < 1e-7);
        assert!((normal_cdf(-1.96) - 0.024_997_895).abs() < 1e-7);
        assert!((normal_cdf(3.0) - 0.998_650_102).abs() < 1e-7);
    }

    #[test]
    fn validation_names_the_field() {
        let field = |c: LgConfig| match c.validate() {
            Err(LgError::Invalid { field, .. }) => field,
            other => panic!("expected an error, got {other:?}"),
        };
        let base = LgConfig::default();
        assert!(base.validate().is_ok());
        assert_eq!(
            field(LgConfig {
                dims: vec![0, 2],
                ..base.clone()
            }),
            "dims"
        );
        assert_eq!(
            field(LgConfig {
                dims: vec![],
                ..base.clone()
            }),
            "dims"
        );
        assert_eq!(
            field(LgConfig {
                rhos: vec![],
                ..base.clone()
            }),
            "rhos"
        );
        assert_eq!(
            field(LgConfig {
                rhos: vec![1.0],
                ..base.clone()
            }),
            "rhos"
        );
        assert_eq!(
            field(LgConfig {
                rhos: vec![-0.3],
                dims: vec![5],
                ..base.clone()
            }),
            "rhos"
        );
        assert!(
            LgConfig {
                rhos: vec![-0.2],
                dims: vec![5],
                ..base.clone()
            }
            .validate()
            .is_ok()
        );
        assert_eq!(
            field(LgConfig {
                runs: 0,
                ..base.clone()
            }),
            "runs"
        );
        assert_eq!(
            field(LgConfig {
                evals: 49,
                ..base.clone()
            }),
            "evals"
        );
        assert_eq!(field(LgConfig { steps: 0, ..base }), "steps");
    }

    #[test]
    fn tiny_grid_shows_kalman_lowest_and_is_deterministic() {
        let cfg = LgConfig {
            dims: vec![2, 10],
            rhos: vec![0.0, 0.5],
            runs: 2,
            steps: 20,
            evals: 500,
            seed: 3,
            ..LgConfig::default()
        };
        let count = std::sync::atomic::AtomicUsize::new(0);
        let tick = || {
            count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        };
        let a = run(&cfg, &tick).unwrap();
        assert_eq!(count.into_inner(), 8);
        assert_eq!(a.cells.len(), 4);
        for c in &a.cells {
            assert!((0.0..=1.0).contains(&c.p_exact) && (0.0..=1.0).contains(&c.p_approx));
            // At D = 10 with 500 evaluations the particle filters' Monte Carlo
            // error is large (measured: PF 0.92-1.07 vs Kalman 0.71-0.76 RMS), so
            // the optimum is lowest by a wide margin, not by luck of the seed.
            if c.dim == 10 {
                let k = c.stats_of(FilterKind::Kalman).mean;
                for f in [FilterKind::Pf, FilterKind::CpfExact, FilterKind::CpfApprox] {
                    assert!(k < c.stats_of(f).mean, "{c:?}");
                }
            }
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(|| run(&cfg, &|| {})).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn cell_files_keep_every_bit_and_name_what_is_wrong() {
        // Values of every magnitude read back bit for bit.
        let mut x = 0.123_456_789_f64;
        let e: Trajectory = std::array::from_fn(|k| {
            (0..50)
                .map(|i| {
                    x = (x * 9.87 + 0.1).fract();
                    x * 10f64.powi(i % 7 - 3) + k as f64
                })
                .collect()
        });
        let bytes = cell_bytes(5, -0.1, 2, &e).unwrap();
        let text = String::from_utf8(bytes.clone()).unwrap();
        assert!(
            text.starts_with(&format!("{CELL_HEADER}\n5,-0.1,2,0,")),
            "{text}"
        );
        let p = Path::new("cells/d5_rho-0.1_run2.csv");
        assert_eq!(cell_file_name(5, -0.1, 2), "d5_rho-0.1_run2.csv");
        let back = parse_cell(p, &bytes, 50, (5, -0.1, 2)).unwrap();
        for (a, b) in e.iter().flatten().zip(back.iter().flatten()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        for (steps, id, want) in [
            (49, (5, -0.1, 2), "has 50 steps, not 49"),
            (51, (5, -0.1, 2), "has 50 steps, not 51"),
            (50, (5, -0.1, 1), "holds (dim 5, rho -0.1, run 2, step 0)"),
            (50, (4, -0.1, 2), "not (dim 4, rho -0.1, run 2, step 0)"),
        ] {
            let err = parse_cell(p, &bytes, steps, id).unwrap_err().to_string();
            assert!(
                err.starts_with("cells/d5_rho-0.1_run2.csv: ")
                    && err.contains(want)
                    && err.ends_with("(delete it to recompute the cell)"),
                "{err}"
            );
        }
        let bad = |body: &str| {
            parse_cell(
                p,
                format!("{CELL_HEADER}\n{body}\n").as_bytes(),
                1,
                (1, 0.0, 0),
            )
            .unwrap_err()
            .to_string()
        };
        assert!(bad("1,0,0,0,1,NaN,1,1").contains("not a finite number"));
        assert!(bad("1,0,0,0,1,-1,1,1").contains("not a finite number >= 0"));
        assert!(bad("1,0,0,0,1,x,1,1").contains("field 5"));
        let err = parse_cell(p, b"dim,rho\n1,0\n", 1, (1, 0.0, 0)).unwrap_err();
        assert!(err.to_string().contains("not the header"), "{err}");
    }

    #[test]
    fn the_store_gives_the_in_memory_results_shards_and_all() {
        let cfg = LgConfig {
            dims: vec![1, 3],
            rhos: vec![0.0, 0.3],
            runs: 2,
            steps: 8,
            evals: 90,
            seed: 1,
            ..LgConfig::default()
        };
        let want = run(&cfg, &|| {}).unwrap();
        let hidden = ProgressBar::hidden();
        let dir = tempfile::tempdir().unwrap();
        let one = run_in(&cfg, dir.path(), Mode::All, false, &hidden).unwrap();
        assert_eq!((one.computed, one.skipped), (8, 0));
        assert_eq!(one.results.as_ref(), Some(&want));
        let again = run_in(&cfg, dir.path(), Mode::All, false, &hidden).unwrap();
        assert_eq!((again.computed, again.skipped), (0, 8));
        assert_eq!(again.results.as_ref(), Some(&want));

        let dir = tempfile::tempdir().unwrap();
        let shard = |k| Mode::Shard(crate::experiments::shard::Shard::new(k, 3).unwrap());
        let s1 = run_in(&cfg, dir.path(), shard(1), false, &hidden).unwrap();
        // Cells 0, 3, 6 of 8.
        assert_eq!((s1.computed, s1.left_to_others), (3, 5));
        assert!(s1.results.is_none() && s1.written.is_empty());
        assert!(!dir.path().join("summary.csv").exists());
        match run_in(&cfg, dir.path(), Mode::Merge, false, &hidden) {
            Err(LgError::Incomplete(Incomplete {
                missing: 5,
                total: 8,
                first,
                ..
            })) => {
                assert_eq!(first, "d1_rho0_run1.csv")
            }
            other => panic!("expected 5 of 8 missing, got {other:?}"),
        }
        assert!(!dir.path().join("summary.csv").exists());
        for k in [2, 3] {
            run_in(&cfg, dir.path(), shard(k), false, &hidden).unwrap();
        }
        let merged = run_in(&cfg, dir.path(), Mode::Merge, false, &hidden).unwrap();
        assert_eq!((merged.computed, merged.skipped), (0, 8));
        assert_eq!(merged.results.as_ref(), Some(&want));
        assert!(matches!(
            run_in(&cfg, dir.path(), shard(1), true, &hidden),
            Err(LgError::Shard(ShardError::WithForce))
        ));
        // Other parameters: refused naming the field; force starts over.
        let other = LgConfig {
            rhos: vec![0.0, 0.2],
            ..cfg.clone()
        };
        match run_in(&other, dir.path(), Mode::All, false, &hidden) {
            Err(LgError::Store(StoreError::Mismatch {
                field: "rhos",
                recorded,
                requested,
                ..
            })) => {
                assert_eq!((recorded.as_str(), requested.as_str()), ("0,0.3", "0,0.2"))
            }
            r => panic!("expected a rhos mismatch, got {r:?}"),
        }
        let fresh = run_in(&other, dir.path(), Mode::All, true, &hidden).unwrap();
        assert_eq!((fresh.computed, fresh.skipped), (8, 0));
    }
}
