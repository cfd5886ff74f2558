//! The ablation study: which of the tracker's knobs matter, measured on the
//! default scene and the harder ones (`scene_sim::Scenario`).
//!
//! A *variant* changes some knobs of a base configuration (by default the
//! tracker's defaults): the resampling scheme and criterion, the process
//! model and its noise scale, the per-pixel occlusion chain. It is written
//! `base` (no change) or as `key=value` pairs joined by `+`, for example
//! `scheme=systematic+resample-when=ess:0.5` or `process=paper`; the keys
//! are the flags of `track` ([`Variant::parse`]).
//!
//! For every scenario and variant the box experiment
//! ([`crate::experiments::boxes`]) runs at one box count into
//! `OUT/<scenario>/<variant>/` (resumable like every box experiment); the
//! variants of one scenario share its simulated sequence
//! (`OUT/sequences/<scenario>-seed<S>/`), and run k of every variant has the
//! same tracking seed, so variants differ only by their knobs. The study
//! runs as one experiment ([`AblationConfig::experiment`], a
//! [`BoxesFamily`] of those box experiments).
//!
//! Outputs: `summary.csv`
//! (`scenario,variant,filter,run,trans_rmse_mm,rot_rmse_deg,visible_trans_rmse_mm,visible_rot_rmse_deg,lost_share,ms_per_frame`),
//! `summary.md` (mean ± std per scenario and variant, and the ratio of the
//! visible-only translation RMSE to `base`) and `ablation.png` (that ratio
//! as a heat map, variants × scenarios).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use cpf::{Criterion, Scheme};
use indicatif::ProgressBar;
use scene_sim::Scenario;
use tracker::depth_model::ModelSettings;
use tracker::process::ProcessModel;

use crate::csv_io;
use crate::experiments::boxes::{
    self, BoxesConfig, BoxesError, BoxesExperiment, BoxesFamily, BoxesStudy, CellRow,
};
use crate::experiments::shard::{Mode, ShardError};
use crate::experiments::store::{self, StoreError};
use crate::experiments::{self, Incomplete};
use crate::plot::{self, Heatmap, PlotError};
use crate::rows::VariantRun;
use tracker::filter_spec::FilterSpec;

/// The files [`write_outputs`] writes, relative to the output directory.
pub const OUTPUT_FILES: [&str; 3] = ["summary.csv", "summary.md", "ablation.png"];

/// The name of the variant that changes nothing.
pub const BASE: &str = "base";

/// What can go wrong in the study.
#[derive(Debug, thiserror::Error)]
pub enum AblationError {
    /// A configuration value out of its domain; `field` is the flag name.
    #[error("{field}: {message}")]
    Invalid {
        /// Field (flag) name.
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// One of the box experiments failed.
    #[error("scenario {scenario}, variant {variant}: {source}")]
    Boxes {
        /// The scenario.
        scenario: Scenario,
        /// The variant.
        variant: String,
        /// What went wrong (boxed: a box experiment's error is large).
        #[source]
        source: Box<BoxesError>,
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
    /// A CSV could not be serialised.
    #[error("{}: {source}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// The CSV error.
        #[source]
        source: csv::Error,
    },
    /// The plot could not be drawn.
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

/// One setting of the knobs: the changes it makes to the base.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Its name as written (`base`, or `key=value+…`).
    pub name: String,
    /// Resampling scheme, if changed.
    pub scheme: Option<Scheme>,
    /// Resampling criterion, if changed.
    pub criterion: Option<Criterion>,
    /// Process model, if changed.
    pub process: Option<ProcessModel>,
    /// Process-noise scale, if changed.
    pub noise_scale: Option<f64>,
    /// p(occluded | visible), if changed.
    pub p_occlude: Option<f64>,
    /// p(occluded | occluded), if changed.
    pub p_stay_occluded: Option<f64>,
}

impl Variant {
    /// Parses `base` or `key=value` pairs joined by `+`; keys: `scheme`,
    /// `resample-when`, `process`, `noise-scale`, `p-occlude`,
    /// `p-stay-occluded` (values as for the flags of `track`). The error is
    /// one line saying what is wrong.
    pub fn parse(spec: &str) -> Result<Variant, String> {
        let spec = spec.trim();
        let mut v = Variant {
            name: spec.to_string(),
            scheme: None,
            criterion: None,
            process: None,
            noise_scale: None,
            p_occlude: None,
            p_stay_occluded: None,
        };
        if spec == BASE {
            return Ok(v);
        }
        if spec.is_empty() {
            return Err("an empty variant (use base for no change)".into());
        }
        for part in spec.split('+') {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| format!("{part:?} in {spec:?} is not key=value"))?;
            let number = |what: &str| -> Result<f64, String> {
                value
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("{what}: {value:?} is not a finite number"))
            };
            let repeated = match key {
                "scheme" => v
                    .scheme
                    .replace(value.parse().map_err(|e: cpf::FilterError| e.to_string())?)
                    .is_some(),
                "resample-when" => v
                    .criterion
                    .replace(value.parse().map_err(|e: cpf::FilterError| e.to_string())?)
                    .is_some(),
                "process" => v
                    .process
                    .replace(
                        value
                            .parse()
                            .map_err(|e: tracker::process::ParamError| e.reason)?,
                    )
                    .is_some(),
                "noise-scale" => v.noise_scale.replace(number(key)?).is_some(),
                "p-occlude" => v.p_occlude.replace(number(key)?).is_some(),
                "p-stay-occluded" => v.p_stay_occluded.replace(number(key)?).is_some(),
                other => {
                    return Err(format!(
                        "unknown key {other:?} in {spec:?} (expected scheme, resample-when, process, noise-scale, p-occlude or p-stay-occluded)"
                    ));
                }
            };
            if repeated {
                return Err(format!("{key} is given twice in {spec:?}"));
            }
        }
        Ok(v)
    }

    /// The variant's directory name under a scenario's directory (its
    /// name, with characters that are awkward in paths replaced).
    pub fn dir_name(&self) -> String {
        self.name
            .chars()
            .map(|c| match c {
                '=' => '-',
                ':' => '_',
                c => c,
            })
            .collect()
    }

    /// `base` with this variant's changes applied.
    pub fn apply(&self, base: &BoxesConfig) -> BoxesConfig {
        BoxesConfig {
            scheme: self.scheme.unwrap_or(base.scheme),
            criterion: self.criterion.unwrap_or(base.criterion),
            model: ModelSettings {
                process: self.process.unwrap_or(base.model.process),
                noise_scale: self.noise_scale.unwrap_or(base.model.noise_scale),
                p_occlude: self.p_occlude.unwrap_or(base.model.p_occlude),
                p_stay_occluded: self.p_stay_occluded.unwrap_or(base.model.p_stay_occluded),
                ..base.model
            },
            ..base.clone()
        }
    }
}

/// The default variants: every scheme × criterion (KL > 2, ESS < N/2),
/// the paper-era process model, half and double the process noise, and a
/// rarer and a stickier occlusion chain.
pub fn default_variants() -> Vec<Variant> {
    [
        BASE,
        "scheme=systematic",
        "scheme=stratified",
        "scheme=residual",
        "resample-when=ess:0.5",
        "scheme=systematic+resample-when=ess:0.5",
        "scheme=stratified+resample-when=ess:0.5",
        "scheme=residual+resample-when=ess:0.5",
        "process=paper",
        "noise-scale=0.5",
        "noise-scale=2",
        "p-occlude=0.02",
        "p-occlude=0.3+p-stay-occluded=0.9",
    ]
    .iter()
    .map(|s| Variant::parse(s).expect("the default variants parse"))
    .collect()
}

/// The study's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct AblationConfig {
    /// The base every variant changes: box count (one), runs, frames,
    /// evaluations, filters, seed, downsampling, knobs. Its `scenario` is
    /// ignored (see `scenarios`).
    pub base: BoxesConfig,
    /// The scenes.
    pub scenarios: Vec<Scenario>,
    /// The variants, in output order.
    pub variants: Vec<Variant>,
}

impl Default for AblationConfig {
    /// 12 boxes, 5 runs of 100 frames, CPF, 2000 evaluations, the four
    /// scenarios, the [`default_variants`], the tracker's defaults as base.
    fn default() -> Self {
        AblationConfig {
            base: BoxesConfig {
                boxes: vec![12],
                runs: 5,
                filters: vec![FilterSpec::Cpf],
                ..BoxesConfig::default()
            },
            // The still-camera scenes (handheld is asked for by name).
            scenarios: vec![
                Scenario::Default,
                Scenario::Crowded,
                Scenario::Fast,
                Scenario::Hidden,
            ],
            variants: default_variants(),
        }
    }
}

impl AblationConfig {
    /// The box experiment of one (scenario, variant).
    pub fn boxes_config(&self, scenario: Scenario, variant: &Variant) -> BoxesConfig {
        BoxesConfig {
            scenario,
            ..variant.apply(&self.base)
        }
    }

    /// Checks every field; the error names the flag.
    pub fn validate(&self) -> Result<(), AblationError> {
        let bad = |field, message: String| Err(AblationError::Invalid { field, message });
        if self.base.boxes.len() != 1 {
            return bad("boxes", "the ablation runs at one box count".into());
        }
        if self.scenarios.is_empty() {
            return bad("scenarios", "the list is empty".into());
        }
        if let Some(scenario) = store::first_duplicate(&self.scenarios) {
            return bad("scenarios", format!("{scenario} is listed twice"));
        }
        if self.variants.is_empty() {
            return bad("variants", "the list is empty".into());
        }
        // The base's own fields name their flags; a variant's, the variant.
        let mut base = self.base.clone();
        base.scenario = self.scenarios[0];
        base.validate().map_err(|e| match e {
            BoxesError::Invalid { field, message } => AblationError::Invalid { field, message },
            source => AblationError::Boxes {
                scenario: self.scenarios[0],
                variant: BASE.into(),
                source: Box::new(source),
            },
        })?;
        for (i, v) in self.variants.iter().enumerate() {
            if self.variants[..i]
                .iter()
                .any(|w| w.name == v.name || w.dir_name() == v.dir_name())
            {
                return bad("variants", format!("{} is listed twice", v.name));
            }
            self.boxes_config(self.scenarios[0], v)
                .validate()
                .map_err(|e| match e {
                    BoxesError::Invalid { field, message } => AblationError::Invalid {
                        field: "variants",
                        message: format!("{}: {field}: {message}", v.name),
                    },
                    source => AblationError::Boxes {
                        scenario: self.scenarios[0],
                        variant: v.name.clone(),
                        source: Box::new(source),
                    },
                })?;
        }
        Ok(())
    }

    /// The sub-directory of one (scenario, variant).
    pub fn sub_dir(out: &Path, scenario: Scenario, variant: &Variant) -> PathBuf {
        out.join(scenario.to_string()).join(variant.dir_name())
    }

    /// The directory holding the shared sequence of a scenario.
    pub fn sequences_dir(&self, out: &Path, scenario: Scenario) -> PathBuf {
        out.join("sequences")
            .join(format!("{scenario}-seed{}", self.base.seed))
    }
}

/// One row of `summary.csv` ([`crate::rows`]).
pub use crate::rows::AblationRow;

/// The study as a [`BoxesStudy`]: its configuration; the members are its
/// (scenario, variant) box experiments ([`AblationConfig::experiment`]).
#[derive(Debug)]
pub struct Ablation {
    cfg: AblationConfig,
}

impl BoxesStudy for Ablation {
    type Label = (Scenario, String);
    type Row = AblationRow;
    type Error = AblationError;

    const NAME: &'static str = "ablation";
    const OUTPUTS: &'static [&'static str] = &OUTPUT_FILES;

    fn member_error((scenario, variant): &(Scenario, String), source: BoxesError) -> AblationError {
        AblationError::Boxes {
            scenario: *scenario,
            variant: variant.clone(),
            source: Box::new(source),
        }
    }

    fn prefix((scenario, variant): &(Scenario, String), index: usize, count: usize) -> String {
        format!("[{}/{count}] {scenario}, {variant}", index + 1)
    }

    fn row((scenario, variant): &(Scenario, String), c: &CellRow) -> AblationRow {
        AblationRow {
            key: VariantRun {
                scenario: scenario.to_string(),
                variant: variant.clone(),
                filter: c.key.filter.name(),
                run: c.key.run,
            },
            metrics: c.metrics,
        }
    }

    fn write_outputs(
        &self,
        out: &Path,
        rows: &[AblationRow],
    ) -> Result<Vec<PathBuf>, AblationError> {
        write_outputs(&self.cfg, rows, out)
    }
}

impl AblationConfig {
    /// The study in `out` as one [`Experiment`](crate::experiments::Experiment)
    /// (validated): one box experiment per (scenario, variant) in
    /// `out/<scenario>/<variant>/`, the variants of a scenario sharing its
    /// sequence.
    pub fn experiment(&self, out: &Path) -> Result<BoxesFamily<Ablation>, AblationError> {
        self.validate()?;
        let shared = Arc::default();
        let mut members = Vec::with_capacity(self.scenarios.len() * self.variants.len());
        for &scenario in &self.scenarios {
            for variant in &self.variants {
                let label = (scenario, variant.name.clone());
                let exp = BoxesExperiment::sharing(
                    self.boxes_config(scenario, variant),
                    Some(self.sequences_dir(out, scenario)),
                    Arc::clone(&shared),
                )
                .map_err(|e| Ablation::member_error(&label, e))?;
                members.push((label, AblationConfig::sub_dir(out, scenario, variant), exp));
            }
        }
        Ok(BoxesFamily {
            study: Ablation { cfg: self.clone() },
            members,
        })
    }
}

/// Runs every (scenario, variant) box experiment (resuming finished cells)
/// and writes the outputs ([`experiments::run`] over
/// [`AblationConfig::experiment`]); returns the rows and the files written.
/// `progress` is one bar for the whole study.
pub fn run(
    cfg: &AblationConfig,
    out: &Path,
    force: bool,
    progress: &ProgressBar,
) -> Result<(Vec<AblationRow>, Vec<PathBuf>), AblationError> {
    let exp = cfg.experiment(out)?;
    let outcome = experiments::run(&exp, out, Mode::All, force, progress)?;
    Ok(outcome.summary.unwrap_or_default())
}

/// Mean ± std of one (scenario, variant, filter) over its runs.
#[derive(Debug, Clone, PartialEq)]
pub struct AblationAggregate {
    /// The scenario.
    pub scenario: String,
    /// The variant.
    pub variant: String,
    /// The filter.
    pub filter: &'static str,
    /// Translation RMSE, mm.
    pub trans_mm: Option<crate::experiments::linear_gaussian::ErrorStats>,
    /// Rotation RMSE, degrees.
    pub rot_deg: Option<crate::experiments::linear_gaussian::ErrorStats>,
    /// Visible-only translation RMSE, mm.
    pub visible_trans_mm: Option<crate::experiments::linear_gaussian::ErrorStats>,
    /// Visible-only rotation RMSE, degrees.
    pub visible_rot_deg: Option<crate::experiments::linear_gaussian::ErrorStats>,
    /// Lost share.
    pub lost_share: Option<crate::experiments::linear_gaussian::ErrorStats>,
    /// Mean ms/frame.
    pub ms_per_frame: f64,
}

/// Aggregates `rows` per (scenario, variant, filter), in `cfg` order.
pub fn aggregate(cfg: &AblationConfig, rows: &[AblationRow]) -> Vec<AblationAggregate> {
    let mut out = Vec::new();
    for scenario in &cfg.scenarios {
        let scenario = scenario.to_string();
        for v in &cfg.variants {
            for f in &cfg.base.filters {
                let cell: Vec<&AblationRow> = rows
                    .iter()
                    .filter(|r| {
                        r.key.scenario == scenario
                            && r.key.variant == v.name
                            && r.key.filter == f.name()
                    })
                    .collect();
                if cell.is_empty() {
                    continue;
                }
                let stats = |g: &dyn Fn(&AblationRow) -> Option<f64>| {
                    boxes::optional_stats(cell.iter().map(|r| g(r)))
                };
                out.push(AblationAggregate {
                    scenario: scenario.clone(),
                    variant: v.name.clone(),
                    filter: f.name(),
                    trans_mm: stats(&|r| Some(r.metrics.trans_rmse_mm)),
                    rot_deg: stats(&|r| Some(r.metrics.rot_rmse_deg)),
                    visible_trans_mm: stats(&|r| r.metrics.visible_trans_rmse_mm),
                    visible_rot_deg: stats(&|r| r.metrics.visible_rot_rmse_deg),
                    lost_share: stats(&|r| r.metrics.lost_share),
                    ms_per_frame: cell.iter().map(|r| r.metrics.ms_per_frame).sum::<f64>()
                        / cell.len() as f64,
                });
            }
        }
    }
    out
}

/// The ratio of `a`'s visible-only translation RMSE to the `base` variant's
/// of the same scenario and filter (NaN without either).
fn ratio_to_base(all: &[AblationAggregate], a: &AblationAggregate) -> f64 {
    let base = all
        .iter()
        .find(|b| b.scenario == a.scenario && b.filter == a.filter && b.variant == BASE);
    match (base.and_then(|b| b.visible_trans_mm), a.visible_trans_mm) {
        (Some(b), Some(x)) if b.mean > 0.0 => x.mean / b.mean,
        _ => f64::NAN,
    }
}

/// The contents of `summary.md`.
pub fn summary_md(cfg: &AblationConfig, rows: &[AblationRow]) -> String {
    let b = &cfg.base;
    let mut s = format!(
        "Ablation: {} boxes, {} runs of {} frames per (scenario, variant), {} evaluations per frame, \
         filters {}, seed {}; base: {} resampling at {}, {} process model × {}, occlusion chain ({}, {}). \
         Mean ± sample std over runs; \"vis.\" is over box-frames at least 30 % visible; \"lost\" is the \
         share of box-frames at least 50 % visible that are more than 30 mm off; \"/ base\" is the \
         visible-only translation RMSE over the base variant's. ms/frame is machine-dependent.\n",
        b.boxes[0],
        b.runs,
        b.frames,
        b.evals,
        b.filters
            .iter()
            .map(|f| f.name())
            .collect::<Vec<_>>()
            .join(", "),
        b.seed,
        b.scheme,
        b.criterion,
        b.model.process,
        b.model.noise_scale,
        b.model.p_occlude,
        b.model.p_stay_occluded,
    );
    let all = aggregate(cfg, rows);
    for scenario in &cfg.scenarios {
        let name = scenario.to_string();
        s += &format!(
            "\n### {name}\n\n| variant | filter | trans. (mm) | rot. (deg) | vis. trans. (mm) | vis. rot. (deg) | lost (%) | / base | ms/frame |\n\
             |---|---|---:|---:|---:|---:|---:|---:|---:|\n"
        );
        for a in all.iter().filter(|a| a.scenario == name) {
            let r = ratio_to_base(&all, a);
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {:.1} |\n",
                a.variant,
                a.filter,
                boxes::fmt_stats(a.trans_mm, 1, 1.0),
                boxes::fmt_stats(a.rot_deg, 1, 1.0),
                boxes::fmt_stats(a.visible_trans_mm, 1, 1.0),
                boxes::fmt_stats(a.visible_rot_deg, 1, 1.0),
                boxes::fmt_stats(a.lost_share, 1, 100.0),
                if r.is_finite() {
                    format!("{r:.2}")
                } else {
                    "–".into()
                },
                a.ms_per_frame
            );
        }
    }
    s
}

/// Writes `summary.csv`, `summary.md` and `ablation.png` into `out`.
pub fn write_outputs(
    cfg: &AblationConfig,
    rows: &[AblationRow],
    out: &Path,
) -> Result<Vec<PathBuf>, AblationError> {
    let csv_path = out.join(OUTPUT_FILES[0]);
    let bytes = csv_io::to_csv(rows).map_err(|source| AblationError::Csv {
        path: csv_path.clone(),
        source,
    })?;
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| AblationError::Io { path, source }
    };
    depth_render::atomic::write_atomic(&csv_path, &bytes).map_err(io(&csv_path))?;
    let md_path = out.join(OUTPUT_FILES[1]);
    depth_render::atomic::write_atomic(&md_path, summary_md(cfg, rows).as_bytes())
        .map_err(io(&md_path))?;

    // The heat map: variants (rows, base at the top) × scenarios, the
    // first filter's visible-only translation RMSE over base, log2-scaled
    // colours from ¼× (blue) to 4× (red).
    let all = aggregate(cfg, rows);
    let filter = cfg.base.filters[0].name();
    let values: Vec<Vec<f64>> = cfg
        .variants
        .iter()
        .rev()
        .map(|v| {
            cfg.scenarios
                .iter()
                .map(|sc| {
                    all.iter()
                        .find(|a| {
                            a.scenario == sc.to_string()
                                && a.variant == v.name
                                && a.filter == filter
                        })
                        .map_or(f64::NAN, |a| ratio_to_base(&all, a))
                })
                .collect()
        })
        .collect();
    let hm = Heatmap {
        title: format!("{filter}: visible-only translation RMSE / base"),
        x_label: "scenario".into(),
        y_label: "variant".into(),
        x_ticks: cfg.scenarios.iter().map(|s| s.to_string()).collect(),
        y_ticks: cfg.variants.iter().rev().map(|v| v.name.clone()).collect(),
        values,
        range: (0.25, 4.0),
        scale_label: "log2 of the ratio".into(),
        decimals: 2,
        log_colours: true,
    };
    let png = out.join(OUTPUT_FILES[2]);
    plot::heatmap(&png, &hm, (1100, 140 + 40 * cfg.variants.len() as u32))?;
    Ok(vec![csv_path, md_path, png])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_parse_and_apply() {
        let v = Variant::parse("scheme=systematic+resample-when=ess:0.5+noise-scale=2").unwrap();
        let base = BoxesConfig::default();
        let c = v.apply(&base);
        assert_eq!(c.scheme, Scheme::Systematic);
        assert_eq!(c.criterion, Criterion::EssBelow(0.5));
        assert_eq!(c.model.noise_scale, 2.0);
        assert_eq!(c.model.process, base.model.process);
        assert_eq!(
            v.dir_name(),
            "scheme-systematic+resample-when-ess_0.5+noise-scale-2"
        );
        assert_eq!(Variant::parse("base").unwrap().apply(&base), base);
        let p = Variant::parse("process=paper").unwrap().apply(&base);
        assert_eq!(p.model.process, ProcessModel::Paper);
    }

    #[test]
    fn bad_variants_say_why() {
        for (spec, needle) in [
            ("scheme", "not key=value"),
            ("colour=red", "unknown key"),
            ("noise-scale=x", "not a finite number"),
            ("noise-scale=1+noise-scale=2", "twice"),
            ("scheme=bogus", "bogus"),
            ("", "empty"),
        ] {
            let e = Variant::parse(spec).unwrap_err();
            assert!(e.contains(needle), "{spec}: {e}");
        }
        let cfg = AblationConfig {
            variants: vec![Variant::parse("p-occlude=0.9").unwrap()],
            ..AblationConfig::default()
        };
        match cfg.validate() {
            Err(AblationError::Invalid { field, message }) => {
                assert_eq!(field, "variants");
                assert!(message.contains("p-stay-occluded"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        let twice = AblationConfig {
            variants: vec![
                Variant::parse("base").unwrap(),
                Variant::parse("base").unwrap(),
            ],
            ..AblationConfig::default()
        };
        assert!(matches!(
            twice.validate(),
            Err(AblationError::Invalid {
                field: "variants",
                ..
            })
        ));
    }

    #[test]
    fn the_default_variants_are_valid() {
        AblationConfig::default().validate().unwrap();
        assert_eq!(default_variants()[0].name, BASE);
    }
}
