//! Flags shared by `track` and the experiments: the resampling scheme and
//! criterion, and the CPF's block order.

use cpf::{BlockOrder, Criterion, Scheme};

/// `--scheme` and `--resample-when`.
#[derive(clap::Args, Clone, Debug)]
pub struct ResamplingArgs {
    /// Resampling scheme: multinomial (the authors'), systematic, stratified
    /// or residual.
    #[arg(long, default_value = "multinomial", value_parser = parse::<Scheme>)]
    pub scheme: Scheme,
    /// When to resample after a block: kl:T (when KL(weights ‖ uniform) > T;
    /// the authors' kl:2), ess:R (when the effective sample size < R·N, R in
    /// (0, 1]), always, or never (the CPF then equals the PF).
    #[arg(long = "resample-when", default_value = "kl:2", value_parser = parse::<Criterion>)]
    pub resample_when: Criterion,
}

/// `--order`.
#[derive(clap::Args, Clone, Debug)]
pub struct OrderArgs {
    /// Order of the CPF's blocks in each frame: fixed (the paper), random
    /// (a new order of the boxes every frame), auto (most informative box
    /// first, learned online from each block's drop in effective sample
    /// size) or model (nearest box first, so occluders come before what
    /// they hide). A box's blocks stay together. See docs/block-order.md.
    /// Ignored by the PF.
    #[arg(long, default_value = "fixed", value_parser = parse::<BlockOrder>)]
    pub order: BlockOrder,
}

/// A clap value parser from `FromStr` with the library's message.
pub fn parse<T>(s: &str) -> Result<T, String>
where
    T: std::str::FromStr<Err = cpf::FilterError>,
{
    s.parse::<T>().map_err(|e| match e {
        cpf::FilterError::InvalidParameter(m) => m,
        other => other.to_string(),
    })
}

/// Parses `--filters` (a comma-separated list of the box experiments'
/// filter names); one error line naming the flag.
pub fn parse_filters(
    items: &[String],
) -> anyhow::Result<Vec<cpf_tracker::experiments::boxes::BoxFilter>> {
    use cpf_tracker::experiments::boxes::BoxFilter;
    crate::lg_cmd::parse_list::<String>("filters", items)?
        .iter()
        .map(|name| {
            BoxFilter::from_name(name).ok_or_else(|| {
                let names: Vec<&str> = BoxFilter::ALL.iter().map(|f| f.name()).collect();
                anyhow::anyhow!(
                    "--filters: unknown filter {name:?} (expected one of {})",
                    names.join(", ")
                )
            })
        })
        .collect()
}

/// `--scenario` and `--min-visible` of the experiments that simulate their
/// sequences.
#[derive(clap::Args, Clone, Debug)]
pub struct SceneArgs {
    /// Kind of simulated scene: default, crowded (two depth layers sweeping
    /// past each other), fast (speed bursts to twice the bounds) or hidden
    /// (boxes crossing behind a screen); see `cpf-tracker simulate --help`.
    #[arg(long, default_value = "default", value_parser = parse_scenario)]
    pub scenario: scene_sim::Scenario,
    /// The simulator's least visible fraction of every box in every frame,
    /// 0–1 (0 turns the constraint off; crowded and hidden ignore it).
    #[arg(long, default_value_t = 0.5)]
    pub min_visible: f64,
}

/// A clap value parser for `--scenario`.
pub fn parse_scenario(s: &str) -> Result<scene_sim::Scenario, String> {
    scene_sim::Scenario::from_name(s.trim()).ok_or_else(|| {
        format!("unknown scenario {s:?} (expected default, crowded, fast or hidden)")
    })
}
