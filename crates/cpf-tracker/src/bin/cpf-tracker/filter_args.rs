//! Flags shared by `track` and the experiments: the resampling scheme and
//! criterion, the model's knobs, and the CPF's block order.

use cpf::{BlockOrder, Criterion, Scheme};

/// `--scheme` and `--resample-when`. Unset flags take the command's
/// default (for `track` and the box experiments the tracker's defaults,
/// with `--paper` the authors' settings).
#[derive(clap::Args, Clone, Debug)]
pub struct ResamplingArgs {
    /// Resampling scheme: multinomial (the authors'), systematic, stratified
    /// or residual [default: systematic (chosen by the ablation, see
    /// docs/ablation.md); multinomial for linear-gaussian and with --paper].
    #[arg(long, value_parser = parse::<Scheme>)]
    pub scheme: Option<Scheme>,
    /// When to resample after a block: kl:T (when KL(weights ‖ uniform) > T;
    /// the authors' kl:2), ess:R (when the effective sample size < R·N, R in
    /// (0, 1]), always, or never (the CPF then equals the PF) [default:
    /// ess:0.5; kl:2 for linear-gaussian and with --paper].
    #[arg(long = "resample-when", value_parser = parse::<Criterion>)]
    pub resample_when: Option<Criterion>,
}

impl ResamplingArgs {
    /// The scheme given, else `default`.
    pub fn scheme_or(&self, default: Scheme) -> Scheme {
        self.scheme.unwrap_or(default)
    }

    /// The criterion given, else `default`.
    pub fn criterion_or(&self, default: Criterion) -> Criterion {
        self.resample_when.unwrap_or(default)
    }
}

/// `--process`, `--noise-scale`, `--p-occlude` and `--p-stay-occluded`:
/// the tracking model's knobs. Unset flags take the tracker's defaults, or
/// with `--paper` the authors' paper-era settings.
#[derive(clap::Args, Clone, Debug)]
pub struct ModelArgs {
    /// Process model of every box: damped (the authors' later tracker:
    /// v' = 0.8·v + σ⊙w with σ = 2.5 mm, 0.02 rad per 1/30 s) or paper (the
    /// ICRA 2015 paper's: no velocity carried over, a pose kick of 2.7 mm
    /// and 0.041 rad per axis per 1/30 s) [default: damped; with --paper
    /// paper].
    #[arg(long, value_parser = parse_process)]
    pub process: Option<tracker::process::ProcessModel>,
    /// Factor on both process-noise standard deviations (> 0) [default: 1].
    #[arg(long, allow_negative_numbers = true)]
    pub noise_scale: Option<f64>,
    /// Per-pixel occlusion chain: p(occluded | visible) per 1/30 s, in
    /// [0, 1] [default: 0.1, the authors'].
    #[arg(long, allow_negative_numbers = true)]
    pub p_occlude: Option<f64>,
    /// Per-pixel occlusion chain: p(occluded | occluded) per 1/30 s, above
    /// --p-occlude and at most 1 [default: 0.7, the authors'].
    #[arg(long, allow_negative_numbers = true)]
    pub p_stay_occluded: Option<f64>,
}

/// The robots' process-model flags (`track`, `experiment arm`).
#[derive(clap::Args, Clone, Debug)]
pub struct JointArgs {
    /// Robots: σ of every rotational joint's process noise, rad/√s (> 0;
    /// the fresh noise moves a joint σ·√dt per frame: 0.8° at 30 Hz for
    /// 0.07, 2.1° for 0.2) [default: 0.2, the authors', with the wiener
    /// process; 0.07 with --joint-process velocity].
    #[arg(long, allow_negative_numbers = true)]
    pub joint_sigma: Option<f64>,
    /// Robots: how joints move from frame to frame. wiener: a random walk
    /// per joint, q' = q + σ·√dt·w (the authors'); velocity: a damped
    /// velocity per joint as the boxes have (v' = 0.8·v + kick, the kick
    /// moving a joint as far per frame as the random walk), reversed when
    /// a joint reflects off a limit; it halved the arm-joint and palm
    /// errors on simulated two-arm sequences (docs/robots.md) [default:
    /// wiener].
    #[arg(long = "joint-process", value_name = "wiener|velocity", value_parser = parse_joint_process)]
    pub joint_process: Option<tracker::process::JointProcess>,
}

impl JointArgs {
    /// `base` with the σ and process given; validated, an error naming the
    /// flag.
    pub fn settings(
        &self,
        base: tracker::depth_model::ModelSettings,
    ) -> anyhow::Result<tracker::depth_model::ModelSettings> {
        validated(base.with_joints(self.joint_process, self.joint_sigma))
    }
}

/// A clap value parser for `--joint-process`.
fn parse_joint_process(s: &str) -> Result<tracker::process::JointProcess, String> {
    s.parse()
        .map_err(|e: tracker::process::ParamError| e.reason)
}

/// The pixel likelihood's flags (`track`, `experiment arm`): the depth
/// noise σ(y) = --pixel-sigma + --pixel-sigma-quad·y² of observed depth y,
/// and the weight of the uniform tail that bounds what one pixel can cost.
#[derive(clap::Args, Clone, Debug)]
pub struct PixelArgs {
    /// Constant part of the pixel depth noise σ(y), metres (> 0) [default:
    /// 0.003, the authors' box tracker; their robot tracker used 0.015 with
    /// --pixel-sigma-quad 0].
    #[arg(long, allow_negative_numbers = true)]
    pub pixel_sigma: Option<f64>,
    /// Depth factor of the pixel depth noise σ(y), per metre (≥ 0; σ grows
    /// with y²) [default: 0.00142478, the authors' box tracker].
    #[arg(long, allow_negative_numbers = true)]
    pub pixel_sigma_quad: Option<f64>,
    /// Weight of the uniform tail of the pixel likelihood, in (0, 1): the
    /// share of readings explained by nothing the model draws [default:
    /// 0.01, the authors'].
    #[arg(long, allow_negative_numbers = true)]
    pub tail_weight: Option<f64>,
}

impl PixelArgs {
    /// `base` with the pixel-model values given; validated, an error naming
    /// the flag.
    pub fn settings(
        &self,
        base: tracker::depth_model::ModelSettings,
    ) -> anyhow::Result<tracker::depth_model::ModelSettings> {
        validated(tracker::depth_model::ModelSettings {
            pixel_sigma: self.pixel_sigma.unwrap_or(base.pixel_sigma),
            pixel_sigma_quad: self.pixel_sigma_quad.unwrap_or(base.pixel_sigma_quad),
            tail_weight: self.tail_weight.unwrap_or(base.tail_weight),
            ..base
        })
    }
}

/// The finer observations of small robot links (`track`, `experiment arm`).
#[derive(clap::Args, Clone, Debug)]
pub struct FineArgs {
    /// Robots: also score a region about each robot group whose links are
    /// small in the image (a hand's fingers cover a few pixels at 80×60)
    /// at a finer resolution, placed every frame from the previous
    /// estimate. auto: the groups whose every link covers at most
    /// --fine-max-area tracking pixels in the first frame; off: the whole
    /// image at the tracking resolution only [default: off].
    #[arg(long, value_name = "off|auto", value_parser = parse_fine_mode)]
    pub fine: Option<tracker::fine::FineMode>,
    /// Downsampling of the full image in the fine regions (≥ 1) [default:
    /// a quarter of --downsample, at least 1: 2 for 8, i.e. 320×240 pixels
    /// from 640×480].
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..))]
    pub fine_downsample: Option<u32>,
    /// Factor of a fine region's log-likelihood (> 0) [default: the ratio
    /// of a fine pixel's area to a tracking pixel's, (fine / tracking
    /// downsample)², so a region counts as much as the tracking pixels it
    /// covers].
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub fine_weight: Option<f64>,
    /// Largest area of a link's box, in tracking pixels (bounding
    /// rectangle, first frame), for its group to get a fine region (> 0)
    /// [default: 40].
    #[arg(long, value_name = "PIXELS", allow_negative_numbers = true)]
    pub fine_max_area: Option<f64>,
}

impl FineArgs {
    /// `base` with the values given (validated with the rest of the
    /// tracking settings, errors naming the flag).
    pub fn config(&self, base: tracker::fine::FineConfig) -> tracker::fine::FineConfig {
        tracker::fine::FineConfig {
            mode: self.fine.unwrap_or(base.mode),
            downsample: self.fine_downsample.unwrap_or(base.downsample),
            weight: self.fine_weight.or(base.weight),
            max_area: self.fine_max_area.unwrap_or(base.max_area),
            ..base
        }
    }
}

/// A clap value parser for `--fine`.
fn parse_fine_mode(s: &str) -> Result<tracker::fine::FineMode, String> {
    s.parse()
}

/// `s` if it validates, else an error naming the flag.
fn validated(
    s: tracker::depth_model::ModelSettings,
) -> anyhow::Result<tracker::depth_model::ModelSettings> {
    s.validate()
        .map_err(|e| anyhow::anyhow!("--{}: {}", e.field, e.reason))?;
    Ok(s)
}

impl ModelArgs {
    /// The settings given, each unset one taken from `base`; validated, an
    /// error naming the flag.
    pub fn settings(
        &self,
        base: tracker::depth_model::ModelSettings,
    ) -> anyhow::Result<tracker::depth_model::ModelSettings> {
        validated(tracker::depth_model::ModelSettings {
            process: self.process.unwrap_or(base.process),
            noise_scale: self.noise_scale.unwrap_or(base.noise_scale),
            p_occlude: self.p_occlude.unwrap_or(base.p_occlude),
            p_stay_occluded: self.p_stay_occluded.unwrap_or(base.p_stay_occluded),
            ..base
        })
    }
}

/// A clap value parser for `--process`.
fn parse_process(s: &str) -> Result<tracker::process::ProcessModel, String> {
    s.parse()
        .map_err(|e: tracker::process::ParamError| e.reason)
}

/// `--camera-motion` (`track` and the box experiments).
#[derive(clap::Args, Clone, Debug)]
pub struct CameraArgs {
    /// Track the camera's own motion: on adds one shared 6-DOF block,
    /// sampled before the boxes' blocks, that moves every box at once about
    /// the camera origin (a damped velocity like a box's, sized for a
    /// hand-held camera: about 0.35 m/s and 60°/s), so each box's blocks
    /// only sample what it moves on its own; for a hand-held or
    /// robot-mounted camera. off: a still camera, every box on its own.
    /// Boxes only, not with robots. See docs/handheld.md.
    #[arg(long = "camera-motion", value_name = "on|off", default_value = "off", value_parser = parse_camera_motion)]
    pub camera_motion: tracker::process::CameraMotion,
}

impl CameraArgs {
    /// `model` with the camera process this flag asks for.
    pub fn apply(
        &self,
        mut model: tracker::depth_model::ModelConfig,
    ) -> tracker::depth_model::ModelConfig {
        model.process.camera = self.camera_motion.process();
        model
    }
}

/// A clap value parser for `--camera-motion`.
fn parse_camera_motion(s: &str) -> Result<tracker::process::CameraMotion, String> {
    s.parse()
        .map_err(|e: tracker::process::ParamError| e.reason)
}

/// `--order`.
#[derive(clap::Args, Clone, Debug)]
pub struct OrderArgs {
    /// Order of the CPF's blocks in each frame: fixed (the paper), random
    /// (a new order of the boxes every frame), auto (most informative box
    /// first, learned online from each block's drop in effective sample
    /// size) or model (nearest box first, so occluders come before what
    /// they hide). A box's blocks stay together. See docs/block-order.md.
    /// Ignored by the PF [default: fixed].
    #[arg(long, value_parser = parse::<BlockOrder>)]
    pub order: Option<BlockOrder>,
}

impl OrderArgs {
    /// The order given, else `default`.
    pub fn order_or(&self, default: BlockOrder) -> BlockOrder {
        self.order.unwrap_or(default)
    }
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
pub fn parse_filters(items: &[String]) -> anyhow::Result<Vec<tracker::filter_spec::FilterSpec>> {
    use cpf_tracker::experiments::boxes::{BOX_FILTERS, box_filter};
    crate::common::parse_list::<String>("filters", items)?
        .iter()
        .map(|name| {
            box_filter(name).ok_or_else(|| {
                anyhow::anyhow!(
                    "--filters: unknown filter {name:?} (expected one of {})",
                    tracker::filter_spec::FilterSpec::names(&BOX_FILTERS)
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
    /// (boxes crossing behind a screen) or handheld (a still scene filmed
    /// by a moving, hand-held camera); see `cpf-tracker simulate --help`.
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
        format!("unknown scenario {s:?} (expected default, crowded, fast, hidden or handheld)")
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracker::depth_model::ModelSettings;
    use tracker::process::JointProcess;

    #[test]
    fn an_unset_joint_sigma_is_the_chosen_process_default() {
        let args = |sigma, process| JointArgs {
            joint_sigma: sigma,
            joint_process: process,
        };
        let base = ModelSettings::default();
        let s = args(None, None).settings(base).unwrap();
        assert_eq!(
            (s.joint_process, s.joint_sigma),
            (JointProcess::Wiener, 0.2)
        );
        let s = args(None, Some(JointProcess::Velocity))
            .settings(base)
            .unwrap();
        assert_eq!(
            (s.joint_process, s.joint_sigma),
            (JointProcess::Velocity, 0.07)
        );
        let s = args(Some(0.3), Some(JointProcess::Velocity))
            .settings(base)
            .unwrap();
        assert_eq!(s.joint_sigma, 0.3);
        let s = args(None, None).settings(ModelSettings::paper()).unwrap();
        assert_eq!(
            (s.joint_process, s.joint_sigma),
            (JointProcess::Wiener, 0.2)
        );
        let e = args(Some(-1.0), None).settings(base).unwrap_err();
        assert!(e.to_string().starts_with("--joint-sigma:"), "{e}");
    }
}
