//! The paper's open question, measured: does the order in which the CPF
//! samples its blocks matter, and does an automatic order help?
//!
//! For every sequence seed and every [`BlockOrder`] the box experiment
//! ([`crate::experiments::boxes`]) runs at one box count with the chosen
//! filters (by default `cpf`, `cpf-object` and `cpf-split`: three
//! groupings of the same coordinates) into `OUT/seed<S>-<order>/`, which is
//! resumable like every box experiment. The tracking seed of a run does not
//! depend on the order, so the runs of two orders on one sequence draw the
//! same process noise and differ only in how the filter orders, weighs and
//! resamples: [`summary_md`] compares them pairwise as well as in the mean.
//! The study runs as one experiment ([`OrderStudyConfig::experiment`], a
//! [`BoxesFamily`] of those box experiments).
//!
//! Outputs: `summary.csv` (`order,filter,seed,run,trans_rmse_mm,rot_rmse_deg,ms_per_frame`),
//! `summary.md` (mean ± std per filter and order, the ratio to `fixed`, and
//! in how many paired runs the order beats `fixed`), and `block_order.png`
//! (mean ± standard error per order, one line per filter).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use cpf::{BlockOrder, Criterion, Scheme};
use indicatif::ProgressBar;
use scene_sim::Scenario;

use crate::csv_io;
use crate::experiments::boxes::{
    self, BoxesConfig, BoxesError, BoxesExperiment, BoxesFamily, BoxesStudy, CellRow,
};
use crate::experiments::linear_gaussian::{self, ErrorStats};
use crate::experiments::shard::{Mode, ShardError};
use crate::experiments::store;
use crate::experiments::store::StoreError;
use crate::experiments::{self, Incomplete};
use crate::plot::{self, PlotError, TransRotText};
use tracker::filter_spec::FilterSpec;

/// The files [`write_outputs`] writes, relative to the output directory.
pub const OUTPUT_FILES: [&str; 3] = ["summary.csv", "summary.md", "block_order.png"];

/// What can go wrong in the study.
#[derive(Debug, thiserror::Error)]
pub enum OrderStudyError {
    /// A configuration value out of its domain; `field` is the flag name.
    #[error("{field}: {message}")]
    Invalid {
        /// Field (flag) name.
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// One of the box experiments failed.
    #[error("seed {seed}, order {order}: {source}")]
    Boxes {
        /// The sequence seed.
        seed: u64,
        /// The order.
        order: BlockOrder,
        /// What went wrong.
        #[source]
        source: BoxesError,
    },
    /// Writing a result file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Drawing the plot failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// A store error outside the box experiments.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// `--shard` / `--merge` misused.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// Cells are missing.
    #[error(transparent)]
    Incomplete(#[from] Incomplete),
}

/// The study's grid.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderStudyConfig {
    /// Box count of every sequence.
    pub boxes: usize,
    /// Sequence seeds: one simulated sequence (and one box experiment per
    /// order) each.
    pub seeds: Vec<u64>,
    /// Tracking runs per (sequence, filter, order).
    pub runs: usize,
    /// Frames per sequence.
    pub frames: usize,
    /// Likelihood evaluations per frame.
    pub evals: usize,
    /// The filters (block groupings) compared.
    pub filters: Vec<FilterSpec>,
    /// The block orders compared.
    pub orders: Vec<BlockOrder>,
    /// Keep every k-th pixel.
    pub downsample: u32,
    /// Resampling scheme of every filter.
    pub scheme: Scheme,
    /// When every filter resamples.
    pub criterion: Criterion,
    /// Which kind of scene the sequences are.
    pub scenario: Scenario,
    /// The simulator's least visible fraction of every box (0: off).
    pub min_visible: f64,
    /// The tracking model's knobs.
    pub model: tracker::depth_model::ModelSettings,
}

impl Default for OrderStudyConfig {
    /// 12 boxes, sequence seeds 0–5, 5 runs of 100 frames, 2000
    /// evaluations, the three CPF groupings, every order, 80×60, the
    /// authors' resampling.
    fn default() -> Self {
        OrderStudyConfig {
            boxes: 12,
            seeds: (0..6).collect(),
            runs: 5,
            frames: 100,
            evals: 2000,
            filters: vec![FilterSpec::Cpf, FilterSpec::CpfObject, FilterSpec::CpfSplit],
            orders: BlockOrder::ALL.to_vec(),
            downsample: 8,
            scheme: BoxesConfig::default().scheme,
            criterion: BoxesConfig::default().criterion,
            scenario: Scenario::Default,
            min_visible: BoxesConfig::default().min_visible,
            model: BoxesConfig::default().model,
        }
    }
}

impl OrderStudyConfig {
    /// The box experiment of one (seed, order).
    pub fn boxes_config(&self, seed: u64, order: BlockOrder) -> BoxesConfig {
        BoxesConfig {
            boxes: vec![self.boxes],
            runs: self.runs,
            frames: self.frames,
            evals: self.evals,
            filters: self.filters.clone(),
            seed,
            downsample: self.downsample,
            scheme: self.scheme,
            criterion: self.criterion,
            order,
            scenario: self.scenario,
            min_visible: self.min_visible,
            model: self.model,
            camera_motion: tracker::process::CameraMotion::Off,
        }
    }

    /// Checks every field; the error names the flag.
    pub fn validate(&self) -> Result<(), OrderStudyError> {
        let bad = |field, message: String| Err(OrderStudyError::Invalid { field, message });
        if self.seeds.is_empty() {
            return bad("seeds", "the list is empty".into());
        }
        if let Some(seed) = store::first_duplicate(&self.seeds) {
            return bad("seeds", format!("{seed} is listed twice"));
        }
        if self.orders.is_empty() {
            return bad("orders", "the list is empty".into());
        }
        if let Some(order) = store::first_duplicate(&self.orders) {
            return bad("orders", format!("{order} is listed twice"));
        }
        self.boxes_config(self.seeds[0], self.orders[0])
            .validate()
            .map_err(|e| match e {
                BoxesError::Invalid { field, message } => {
                    OrderStudyError::Invalid { field, message }
                }
                source => OrderStudyError::Boxes {
                    seed: self.seeds[0],
                    order: self.orders[0],
                    source,
                },
            })
    }

    /// The sub-directory of one (seed, order) under the output directory.
    pub fn sub_dir(out: &Path, seed: u64, order: BlockOrder) -> PathBuf {
        out.join(format!("seed{seed}-{order}"))
    }
}

/// One row of `summary.csv` ([`crate::rows`]).
pub use crate::rows::OrderRow;

/// The study as a [`BoxesStudy`]: its configuration; the members are its
/// (seed, order) box experiments ([`OrderStudyConfig::experiment`]).
#[derive(Debug)]
pub struct OrderStudy {
    cfg: OrderStudyConfig,
}

impl BoxesStudy for OrderStudy {
    type Label = (u64, BlockOrder);
    type Row = OrderRow;
    type Error = OrderStudyError;

    const NAME: &'static str = "block-order";
    const OUTPUTS: &'static [&'static str] = &OUTPUT_FILES;

    fn member_error(&(seed, order): &(u64, BlockOrder), source: BoxesError) -> OrderStudyError {
        OrderStudyError::Boxes {
            seed,
            order,
            source,
        }
    }

    fn prefix((seed, order): &(u64, BlockOrder), index: usize, count: usize) -> String {
        format!("[{}/{count}] seed {seed}, order {order}", index + 1)
    }

    fn row(&(seed, order): &(u64, BlockOrder), cell: &CellRow) -> OrderRow {
        OrderRow {
            order,
            filter: cell.key.filter.name(),
            seed,
            run: cell.key.run,
            trans_rmse_mm: cell.metrics.trans_rmse_mm,
            rot_rmse_deg: cell.metrics.rot_rmse_deg,
            ms_per_frame: cell.metrics.ms_per_frame,
        }
    }

    fn write_outputs(
        &self,
        out: &Path,
        rows: &[OrderRow],
    ) -> Result<Vec<PathBuf>, OrderStudyError> {
        write_outputs(&self.cfg, rows, out)
    }
}

impl OrderStudyConfig {
    /// The study in `out` as one [`Experiment`](crate::experiments::Experiment)
    /// (validated): one box experiment per (seed, order) in
    /// `out/seed<S>-<order>/`, each with its own sequence (kept in memory
    /// while its cells are tracked).
    pub fn experiment(&self, out: &Path) -> Result<BoxesFamily<OrderStudy>, OrderStudyError> {
        self.validate()?;
        // One sequence in memory at a time between the members.
        let shared = Arc::default();
        let mut members = Vec::with_capacity(self.seeds.len() * self.orders.len());
        for &seed in &self.seeds {
            for &order in &self.orders {
                let exp = BoxesExperiment::sharing(
                    self.boxes_config(seed, order),
                    None,
                    Arc::clone(&shared),
                )
                .map_err(|e| OrderStudy::member_error(&(seed, order), e))?;
                members.push((
                    (seed, order),
                    OrderStudyConfig::sub_dir(out, seed, order),
                    exp,
                ));
            }
        }
        Ok(BoxesFamily {
            study: OrderStudy { cfg: self.clone() },
            members,
        })
    }
}

/// Runs every (seed, order) box experiment (resuming finished cells) and
/// writes the outputs ([`experiments::run`] over
/// [`OrderStudyConfig::experiment`]); returns the rows and the files
/// written. `progress` is one bar for the whole study.
pub fn run(
    cfg: &OrderStudyConfig,
    out: &Path,
    force: bool,
    progress: &ProgressBar,
) -> Result<(Vec<OrderRow>, Vec<PathBuf>), OrderStudyError> {
    let exp = cfg.experiment(out)?;
    let outcome = experiments::run(&exp, out, Mode::All, force, progress)?;
    Ok(outcome.summary.unwrap_or_default())
}

/// Mean ± std of one (filter, order) over every seed and run, and its
/// comparison with `fixed`.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderAggregate {
    /// The filter.
    pub filter: &'static str,
    /// The order.
    pub order: BlockOrder,
    /// Translation RMSE, mm.
    pub trans_mm: ErrorStats,
    /// Rotation RMSE, degrees.
    pub rot_deg: ErrorStats,
    /// Runs pooled.
    pub runs: usize,
    /// Paired runs (same seed and run index) where this order's
    /// translation RMSE is below `fixed`'s, and how many pairs there are
    /// (`None` without `fixed`).
    pub wins_vs_fixed: Option<(usize, usize)>,
    /// Mean ms per frame.
    pub ms_per_frame: f64,
}

/// Aggregates `rows` per (filter, order), in the configuration's order.
pub fn aggregate(cfg: &OrderStudyConfig, rows: &[OrderRow]) -> Vec<OrderAggregate> {
    let mut out = Vec::new();
    for f in &cfg.filters {
        let name = f.name();
        let fixed: Vec<&OrderRow> = rows
            .iter()
            .filter(|r| r.filter == name && r.order == BlockOrder::Fixed)
            .collect();
        for &order in &cfg.orders {
            let cell: Vec<&OrderRow> = rows
                .iter()
                .filter(|r| r.filter == name && r.order == order)
                .collect();
            if cell.is_empty() {
                continue;
            }
            let t: Vec<f64> = cell.iter().map(|r| r.trans_rmse_mm).collect();
            let a: Vec<f64> = cell.iter().map(|r| r.rot_rmse_deg).collect();
            let wins_vs_fixed = (!fixed.is_empty()).then(|| {
                let mut pairs = 0;
                let mut wins = 0;
                for r in &cell {
                    if let Some(b) = fixed.iter().find(|b| b.seed == r.seed && b.run == r.run) {
                        pairs += 1;
                        wins += usize::from(r.trans_rmse_mm < b.trans_rmse_mm);
                    }
                }
                (wins, pairs)
            });
            out.push(OrderAggregate {
                filter: name,
                order,
                trans_mm: linear_gaussian::stats(&t),
                rot_deg: linear_gaussian::stats(&a),
                runs: cell.len(),
                wins_vs_fixed,
                ms_per_frame: cell.iter().map(|r| r.ms_per_frame).sum::<f64>() / cell.len() as f64,
            });
        }
    }
    out
}

/// The contents of `summary.md`.
pub fn summary_md(cfg: &OrderStudyConfig, rows: &[OrderRow]) -> String {
    let agg = aggregate(cfg, rows);
    let names = |v: Vec<String>| v.join(", ");
    let mut s = format!(
        "Block-order study: {} boxes, sequence seeds {}, {} runs per (sequence, filter, order), {} frames, \
         {} evaluations per frame, filters {}, orders {}, downsampled by {}, resampling {} when {}. \
         RMSE over every frame and box of a run; mean ± sample std over all runs of all sequences. \
         \"vs fixed\" is the ratio of mean translation RMSE to the fixed order's, and \"wins\" counts \
         the paired runs (same sequence, same tracking seed) with a lower translation RMSE than fixed. \
         ms/frame is machine-dependent.\n\n",
        cfg.boxes,
        names(cfg.seeds.iter().map(|s| s.to_string()).collect()),
        cfg.runs,
        cfg.frames,
        cfg.evals,
        names(cfg.filters.iter().map(|f| f.name().to_string()).collect()),
        names(cfg.orders.iter().map(|o| o.to_string()).collect()),
        cfg.downsample,
        cfg.scheme,
        cfg.criterion
    );
    s += "| filter | order | runs | translation RMSE (mm) | rotation RMSE (deg) | vs fixed | wins vs fixed | ms/frame |\n";
    s += "|---|---|---:|---:|---:|---:|---:|---:|\n";
    for a in &agg {
        let base = agg
            .iter()
            .find(|b| b.filter == a.filter && b.order == BlockOrder::Fixed);
        let ratio = base.map_or("–".to_string(), |b| {
            format!("{:.2}", a.trans_mm.mean / b.trans_mm.mean)
        });
        let wins = a
            .wins_vs_fixed
            .map_or("–".to_string(), |(w, n)| format!("{w}/{n}"));
        s += &format!(
            "| {} | {} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {ratio} | {wins} | {:.1} |\n",
            a.filter,
            a.order,
            a.runs,
            a.trans_mm.mean,
            a.trans_mm.std,
            a.rot_deg.mean,
            a.rot_deg.std,
            a.ms_per_frame
        );
    }
    s += "\nPer sequence (mean translation / rotation RMSE over its runs):\n\n| filter | order |";
    for seed in &cfg.seeds {
        s += &format!(" seed {seed} |");
    }
    s += "\n|---|---|";
    s += &"---:|".repeat(cfg.seeds.len());
    s += "\n";
    for f in &cfg.filters {
        for &order in &cfg.orders {
            s += &format!("| {} | {order} |", f.name());
            for &seed in &cfg.seeds {
                let c: Vec<&OrderRow> = rows
                    .iter()
                    .filter(|r| r.filter == f.name() && r.order == order && r.seed == seed)
                    .collect();
                if c.is_empty() {
                    s += " – |";
                } else {
                    let n = c.len() as f64;
                    let t = c.iter().map(|r| r.trans_rmse_mm).sum::<f64>() / n;
                    let a = c.iter().map(|r| r.rot_rmse_deg).sum::<f64>() / n;
                    s += &format!(" {t:.1} / {a:.1} |");
                }
            }
            s += "\n";
        }
    }
    s
}

/// Draws `block_order.png`: translation (left) and rotation (right) RMSE,
/// mean ± standard error over runs, against the order (x = its position in
/// the configuration, named in the axis label), one line per filter.
pub fn plot(cfg: &OrderStudyConfig, rows: &[OrderRow], path: &Path) -> Result<(), OrderStudyError> {
    let agg = aggregate(cfg, rows);
    let x: Vec<f64> = (1..=cfg.orders.len()).map(|k| k as f64).collect();
    let label = format!(
        "block order ({})",
        cfg.orders
            .iter()
            .enumerate()
            .map(|(k, o)| format!("{} {o}", k + 1))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // Error bars: the standard error of the mean over runs.
    let se = |s: ErrorStats, runs: usize| (s.mean, s.std / (runs as f64).sqrt());
    let lines = boxes::filter_lines(
        &cfg.filters,
        cfg.orders.len(),
        [(f64::NAN, f64::NAN); 2],
        |f, k| {
            agg.iter()
                .find(|a| a.filter == f.name() && a.order == cfg.orders[k])
                .map(|a| [se(a.trans_mm, a.runs), se(a.rot_deg, a.runs)])
        },
    );
    let text = TransRotText {
        titles: [
            format!("{} boxes: translation RMSE by block order", cfg.boxes),
            format!("{} boxes: rotation RMSE by block order", cfg.boxes),
        ],
        x_label: label,
        y_labels: [
            "translation RMSE (mm), mean ± s.e.".into(),
            "rotation RMSE (deg), mean ± s.e.".into(),
        ],
    };
    plot::trans_rot_plot(path, text, x, &lines)?;
    Ok(())
}

/// Writes `summary.csv`, `summary.md` and `block_order.png` into `out`.
pub fn write_outputs(
    cfg: &OrderStudyConfig,
    rows: &[OrderRow],
    out: &Path,
) -> Result<Vec<PathBuf>, OrderStudyError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| OrderStudyError::Io { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let paths: Vec<PathBuf> = OUTPUT_FILES.iter().map(|n| out.join(n)).collect();
    // The summary goes last, so a failure leaves no finished-looking table.
    for p in &paths {
        match std::fs::remove_file(p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(p)(e)),
        }
    }
    plot(cfg, rows, &paths[2])?;
    depth_render::atomic::write_atomic(&paths[1], summary_md(cfg, rows).as_bytes())
        .map_err(io(&paths[1]))?;
    csv_io::write_csv(&paths[0], rows).map_err(io(&paths[0]))?;
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(order: BlockOrder, seed: u64, run: usize, t: f64) -> OrderRow {
        OrderRow {
            order,
            filter: "cpf",
            seed,
            run,
            trans_rmse_mm: t,
            rot_rmse_deg: t / 2.0,
            ms_per_frame: 1.0,
        }
    }

    #[test]
    fn aggregates_pair_runs_with_the_fixed_order() {
        let cfg = OrderStudyConfig {
            seeds: vec![0, 1],
            runs: 2,
            filters: vec![FilterSpec::Cpf],
            orders: vec![BlockOrder::Fixed, BlockOrder::Auto],
            ..OrderStudyConfig::default()
        };
        let rows = vec![
            row(BlockOrder::Fixed, 0, 0, 10.0),
            row(BlockOrder::Fixed, 0, 1, 20.0),
            row(BlockOrder::Fixed, 1, 0, 30.0),
            row(BlockOrder::Fixed, 1, 1, 40.0),
            row(BlockOrder::Auto, 0, 0, 9.0),
            row(BlockOrder::Auto, 0, 1, 21.0),
            row(BlockOrder::Auto, 1, 0, 29.0),
            row(BlockOrder::Auto, 1, 1, 39.0),
        ];
        let agg = aggregate(&cfg, &rows);
        assert_eq!(agg.len(), 2);
        assert_eq!(agg[0].wins_vs_fixed, Some((0, 4)));
        assert_eq!(agg[1].wins_vs_fixed, Some((3, 4)));
        assert!((agg[1].trans_mm.mean - 24.5).abs() < 1e-12);
        let md = summary_md(&cfg, &rows);
        assert!(md.contains("| cpf | auto | 4 | 24.50 ± "), "{md}");
        assert!(md.contains("| 0.98 | 3/4 |"), "{md}");
        assert!(
            md.contains("| cpf | auto | 15.0 / 7.5 | 34.0 / 17.0 |"),
            "{md}"
        );
    }

    #[test]
    fn validation_names_the_flag() {
        let field = |c: OrderStudyConfig| match c.validate() {
            Err(OrderStudyError::Invalid { field, .. }) => field,
            other => panic!("expected an error, got {other:?}"),
        };
        let base = OrderStudyConfig::default();
        assert!(base.validate().is_ok());
        assert_eq!(
            field(OrderStudyConfig {
                seeds: vec![],
                ..base.clone()
            }),
            "seeds"
        );
        assert_eq!(
            field(OrderStudyConfig {
                seeds: vec![1, 1],
                ..base.clone()
            }),
            "seeds"
        );
        assert_eq!(
            field(OrderStudyConfig {
                orders: vec![BlockOrder::Auto, BlockOrder::Auto],
                ..base.clone()
            }),
            "orders"
        );
        assert_eq!(
            field(OrderStudyConfig {
                evals: 10,
                ..base.clone()
            }),
            "evals"
        );
        assert_eq!(field(OrderStudyConfig { runs: 0, ..base }), "runs");
    }
}
