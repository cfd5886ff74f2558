//! Lost-track detection and recovery.
//!
//! **Confidence.** After each frame the estimated (mean) poses of all boxes
//! are rendered once together and each box once alone ([`evidence`]). Over
//! the pixels where a box is the nearest rendered surface (its own visible
//! pixels) and the observation is valid, each pixel is one of
//! - *agree*: `|y − d| ≤ k·σ(y)` (σ of the pixel model, `k` =
//!   [`RecoveryConfig::agree_sigmas`]);
//! - *behind*: `y > d + k·σ(y)`: the camera sees through where the box
//!   should be, evidence that it is not there;
//! - *front*: `y < d − k·σ(y)`: something nearer hides it, no evidence
//!   either way.
//!
//! The confidence is `agree / (agree + behind)`, defined only when
//! `agree + behind ≥ min_pixels` ([`Evidence::confidence`]); a fully
//! hidden or off-screen box has none (written as an empty field).
//!
//! **Lost.** A box is declared lost ([`LostMonitor`]) when its confidence
//! has been defined and below [`RecoveryConfig::lost_below`] for
//! [`RecoveryConfig::lost_after`] frames in a row (frames without a
//! confidence neither count nor reset the run), and found again when a
//! frame's confidence reaches [`RecoveryConfig::found_above`].
//!
//! **Search.** A box is searched for while it is lost, or once it has had
//! no confidence for [`RecoveryConfig::lost_after`] frames (hidden: it may
//! come out elsewhere), and always while it has never been placed (a run
//! started without its pose that has not detected it yet).
//!
//! With [`SearchMethod::Detect`] (always for boxes never placed) the detector looks for the
//! searched boxes in the pixels the other boxes do not explain, and a share
//! of each searched box's particles is drawn about its hypotheses, the
//! weights corrected for that mixture proposal ([`crate::acquire`]).
//!
//! With [`SearchMethod::Regions`] (the default otherwise) the places it may be are the *unexplained regions*
//! of the observation ([`unexplained_regions`]): connected pixels in front
//! of the learnt static background ([`Background`], the farthest depth
//! seen at each pixel) that no box which is not searched for explains.
//! Each searched box takes the nearest region (in the image) that has a
//! plausible size for it and lies within reach of where it was last
//! confidently tracked ([`RecoveryConfig::max_speed`]), and its particles
//! are redrawn about the region's centre ([`Recovery::after_frame`],
//! [`respread`]); the next frame's blocks refine them with the ordinary
//! likelihood. Optionally ([`RecoveryConfig::widen`]) a lost box with no
//! region is re-spread about its own estimate instead.
//!
//! The draws come from a counter-based generator keyed by `(seed, frame,
//! object, particle)`, so they do not depend on thread count. The cost per
//! frame is one render of every box plus one per box at the tracking
//! resolution (80×60), and when a box is searched for one more render and
//! a pass over the image: small next to the filter's 2000 evaluations.
//! It runs between frames: the filter's loops are untouched.

use cpf::rng::{CounterRng, hash2};
use depth_render::raster::Rasterizer;
use depth_render::{Camera, NO_SURFACE, RenderError, Shape};
use nalgebra::{Isometry3, Translation3, Vector3, Vector6};
use rand_distr::{Distribution, StandardNormal};

use crate::acquire::{
    AcquireConfig, Components, FullFrame, detect_boxes, detection_factor, log_correction, normal,
    search_volume,
};
use crate::depth_model::RigidState;
use crate::likelihood::PixelModel;
use crate::pose::apply_delta;
use crate::process::ParamError;

/// How a searched box is looked for (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SearchMethod {
    /// The detector, and a mixture proposal about its hypotheses (always
    /// used for boxes never placed yet).
    Detect,
    /// The nearest unexplained region, every particle redrawn about it
    /// (the default: measured better than the detector on the crowded,
    /// fast and hidden scenes, docs/detection.md).
    #[default]
    Regions,
}

impl SearchMethod {
    /// Both methods.
    pub const ALL: [SearchMethod; 2] = [SearchMethod::Detect, SearchMethod::Regions];

    /// The flag value.
    pub fn name(self) -> &'static str {
        match self {
            SearchMethod::Detect => "detect",
            SearchMethod::Regions => "regions",
        }
    }
}

impl std::fmt::Display for SearchMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SearchMethod {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        SearchMethod::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown search method `{s}` (detect or regions)"))
    }
}

/// Settings of lost-track detection and recovery (the defaults are this
/// project's choices, measured in docs/recovery.md; the authors' tracker
/// had no recovery).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryConfig {
    /// Search for lost (and long-hidden) boxes and redraw their particles
    /// (detection and the confidence run either way).
    pub enabled: bool,
    /// Half-width of the agreement band, in σ(y) of the pixel model.
    pub agree_sigmas: f64,
    /// Least agree + behind pixels for a confidence to be defined.
    pub min_pixels: usize,
    /// A confidence below this counts towards being lost.
    pub lost_below: f64,
    /// Frames in a row with a confidence below `lost_below` before a box
    /// is declared lost.
    pub lost_after: usize,
    /// A lost box is found again at a confidence of at least this.
    pub found_above: f64,
    /// Translation spread (metres, per axis) of a search about an
    /// unexplained region, and of the first re-spread of a lost box about
    /// its estimate ([`RecoveryConfig::widen`]; that one grows with
    /// √(frames lost)).
    pub spread_translation: f64,
    /// Rotation spread (radians, per axis), as `spread_translation`.
    pub spread_rotation: f64,
    /// Cap on the growing translation spread, metres.
    pub max_spread_translation: f64,
    /// Cap on the growing rotation spread, radians.
    pub max_spread_rotation: f64,
    /// How far (metres) in front of the learnt background an unexplained
    /// observation must be to count as a place a box may be.
    pub foreground_margin: f64,
    /// Least size of an unexplained region a box is searched in, as a
    /// share of the box's rendered area (rescaled to the region's depth);
    /// the largest is that area over this share.
    pub region_share: f64,
    /// Re-spread a lost box about its own estimate when no region fits.
    pub widen: bool,
    /// Also search for boxes that have had no confidence (hidden) for
    /// `lost_after` frames, not only for lost ones.
    pub search_hidden: bool,
    /// Fastest a box is assumed to move, m/s: a region is searched only
    /// within this speed times the time since the box was last confidently
    /// tracked (plus one frame interval) of where it was then.
    pub max_speed: f64,
    /// How a searched box is looked for.
    pub search: SearchMethod,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        RecoveryConfig {
            // Off by default: it lowers the lost share on the fast, hidden
            // and crowded scenes but raises the visible-only RMSE on hidden
            // and crowded ones (docs/recovery.md).
            enabled: false,
            agree_sigmas: 3.0,
            min_pixels: 8,
            lost_below: 0.5,
            lost_after: 3,
            found_above: 0.7,
            spread_translation: 0.02,
            spread_rotation: 10f64.to_radians(),
            max_spread_translation: 0.08,
            max_spread_rotation: 35f64.to_radians(),
            foreground_margin: 0.05,
            region_share: 0.3,
            widen: false,
            search_hidden: true,
            max_speed: 1.0,
            search: SearchMethod::Regions,
        }
    }
}

impl RecoveryConfig {
    /// Checks every field is finite and in range; the error names the
    /// field as its `track` flag (without the dashes).
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |field, v: f64, what: &str| ParamError {
            field,
            flag: None,
            reason: format!("must be {what}, got {v}"),
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        if !pos(self.agree_sigmas) {
            return Err(bad("recover-sigmas", self.agree_sigmas, "> 0"));
        }
        if self.min_pixels == 0 {
            return Err(bad("recover-min-pixels", 0.0, "≥ 1"));
        }
        if !unit(self.lost_below) {
            return Err(bad("recover-below", self.lost_below, "in [0, 1]"));
        }
        if self.lost_after == 0 {
            return Err(bad("recover-after", 0.0, "≥ 1"));
        }
        if !(unit(self.found_above) && self.found_above >= self.lost_below) {
            return Err(bad(
                "recover-found",
                self.found_above,
                "in [0, 1] and ≥ --recover-below",
            ));
        }
        if !nonneg(self.spread_translation) {
            return Err(bad(
                "recover-spread-mm",
                self.spread_translation * 1e3,
                "≥ 0",
            ));
        }
        if !nonneg(self.spread_rotation) {
            return Err(bad(
                "recover-spread-deg",
                self.spread_rotation.to_degrees(),
                "≥ 0",
            ));
        }
        if !(nonneg(self.max_spread_translation)
            && self.max_spread_translation >= self.spread_translation)
        {
            return Err(bad(
                "recover-max-spread-mm",
                self.max_spread_translation * 1e3,
                "≥ --recover-spread-mm",
            ));
        }
        if !(nonneg(self.max_spread_rotation) && self.max_spread_rotation >= self.spread_rotation) {
            return Err(bad(
                "recover-max-spread-deg",
                self.max_spread_rotation.to_degrees(),
                "≥ --recover-spread-deg",
            ));
        }
        if !pos(self.foreground_margin) {
            return Err(bad(
                "recover-margin-mm",
                self.foreground_margin * 1e3,
                "> 0",
            ));
        }
        if !pos(self.max_speed) {
            return Err(bad("recover-max-speed", self.max_speed, "> 0"));
        }
        if !(self.region_share.is_finite() && self.region_share > 0.0 && self.region_share <= 1.0) {
            return Err(bad("recover-region-share", self.region_share, "in (0, 1]"));
        }
        Ok(())
    }

    /// The (translation m, rotation rad) spread of a re-spread after a box
    /// has been lost `frames` frames (≥ 1).
    pub fn spread(&self, frames: usize) -> (f64, f64) {
        let g = (frames.max(1) as f64).sqrt();
        (
            (self.spread_translation * g).min(self.max_spread_translation),
            (self.spread_rotation * g).min(self.max_spread_rotation),
        )
    }
}

/// One box's pixel evidence for its estimated pose (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Evidence {
    /// Own visible pixels whose observation agrees with the rendered depth.
    pub agree: usize,
    /// Own visible pixels observed clearly behind the rendered surface.
    pub behind: usize,
    /// Own visible pixels observed clearly in front (occluded).
    pub front: usize,
    /// Pixels the box renders on its own (hidden by other boxes or not).
    pub drawn: usize,
}

impl Evidence {
    /// `agree / (agree + behind)`, or `None` with fewer than `min_pixels`
    /// such pixels.
    pub fn confidence(&self, min_pixels: usize) -> Option<f64> {
        let n = self.agree + self.behind;
        (n >= min_pixels.max(1)).then(|| self.agree as f64 / n as f64)
    }

    /// Classifies one pixel: observation `y`, rendered depth `d` (both
    /// metres, `y` valid), band `k` σ(y).
    pub fn add(&mut self, pixel: &PixelModel, y: f64, d: f64, k: f64) {
        let band = k * pixel.sigma(y);
        if y > d + band {
            self.behind += 1;
        } else if y < d - band {
            self.front += 1;
        } else {
            self.agree += 1;
        }
    }
}

/// Scratch images for [`evidence`] (reused between frames).
#[derive(Debug, Default, Clone)]
pub struct EvidenceScratch {
    all: Vec<f32>,
    one: Vec<f32>,
}

/// Each box's [`Evidence`] at `poses` against the observed (downsampled)
/// depth `obs`, rendered with `raster` (the tracking camera).
///
/// # Panics
/// If `obs` does not match the camera or `poses` the shapes.
pub fn evidence(
    raster: &Rasterizer,
    shapes: &[Shape],
    poses: &[Isometry3<f64>],
    obs: &[f32],
    pixel: &PixelModel,
    k: f64,
    scratch: &mut EvidenceScratch,
) -> Vec<Evidence> {
    evidence_of_first(raster, shapes, poses, shapes.len(), obs, pixel, k, scratch)
}

/// [`evidence`] of the first `scored` boxes only, every box of `shapes`
/// drawn as a possible occluder (a scene's free boxes, with its robot
/// links in front of or behind them).
///
/// # Panics
/// As [`evidence`], and if `scored > shapes.len()`.
#[allow(clippy::too_many_arguments)]
pub fn evidence_of_first(
    raster: &Rasterizer,
    shapes: &[Shape],
    poses: &[Isometry3<f64>],
    scored: usize,
    obs: &[f32],
    pixel: &PixelModel,
    k: f64,
    scratch: &mut EvidenceScratch,
) -> Vec<Evidence> {
    assert!(scored <= shapes.len(), "scored boxes among the shapes");
    let cam = raster.camera();
    let width = cam.width as usize;
    let n = width * cam.height as usize;
    assert_eq!(obs.len(), n, "observation size");
    assert_eq!(shapes.len(), poses.len(), "one pose per shape");
    scratch.all.resize(n, NO_SURFACE);
    scratch.one.resize(n, NO_SURFACE);
    let full = raster.full_rect();
    raster.clear(full, &mut scratch.all);
    for (s, p) in shapes.iter().zip(poses) {
        raster.draw_box(s, p, full, &mut scratch.all);
    }
    let mut out = Vec::with_capacity(scored);
    for (s, p) in shapes.iter().zip(poses).take(scored) {
        let mut e = Evidence::default();
        if let Some(r) = raster.footprint(s, p) {
            raster.clear(r, &mut scratch.one);
            raster.draw_box(s, p, r, &mut scratch.one);
            for row in r.y0 as usize..=r.y1 as usize {
                for col in r.x0 as usize..=r.x1 as usize {
                    let i = row * width + col;
                    let d = scratch.one[i];
                    if !d.is_finite() {
                        continue;
                    }
                    e.drawn += 1;
                    // Its own visible pixel: nothing nearer.
                    if d > scratch.all[i] {
                        continue;
                    }
                    let y = obs[i] as f64;
                    if pixel.is_valid_observation(y) {
                        e.add(pixel, y, d as f64, k);
                    }
                }
            }
        }
        out.push(e);
    }
    out
}

/// One box's detection state after a frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObjectStatus {
    /// Its confidence this frame (`None`: too few unoccluded pixels).
    pub confidence: Option<f64>,
    /// Whether it is lost after this frame.
    pub lost: bool,
    /// Frames it has been lost, this one included (0 when not lost).
    pub lost_frames: usize,
    /// Frames in a row, this one included, without a confidence (0 when
    /// it has one).
    pub unseen_frames: usize,
}

/// Per-box lost detection over frames (see the module docs).
#[derive(Debug, Clone)]
pub struct LostMonitor {
    config: RecoveryConfig,
    low_run: Vec<usize>,
    lost_frames: Vec<usize>,
    unseen: Vec<usize>,
}

impl LostMonitor {
    /// A monitor of `objects` boxes, none lost.
    pub fn new(config: RecoveryConfig, objects: usize) -> Self {
        LostMonitor {
            config,
            low_run: vec![0; objects],
            lost_frames: vec![0; objects],
            unseen: vec![0; objects],
        }
    }

    /// Takes one frame's evidence (one per box) and returns every box's
    /// status after it.
    ///
    /// # Panics
    /// If `evidence` does not have one entry per box.
    pub fn update(&mut self, evidence: &[Evidence]) -> Vec<ObjectStatus> {
        assert_eq!(evidence.len(), self.low_run.len(), "one evidence per box");
        let c = &self.config;
        evidence
            .iter()
            .enumerate()
            .map(|(j, e)| {
                let conf = e.confidence(c.min_pixels);
                match conf {
                    Some(v) if v < c.lost_below => self.low_run[j] += 1,
                    Some(_) => self.low_run[j] = 0,
                    None => {}
                }
                self.unseen[j] = if conf.is_some() {
                    0
                } else {
                    self.unseen[j] + 1
                };
                if self.lost_frames[j] > 0 {
                    if conf.is_some_and(|v| v >= c.found_above) {
                        self.lost_frames[j] = 0;
                        self.low_run[j] = 0;
                    } else {
                        self.lost_frames[j] += 1;
                    }
                } else if self.low_run[j] >= c.lost_after {
                    self.lost_frames[j] = 1;
                }
                ObjectStatus {
                    confidence: conf,
                    lost: self.lost_frames[j] > 0,
                    lost_frames: self.lost_frames[j],
                    unseen_frames: self.unseen[j],
                }
            })
            .collect()
    }
}

/// A connected region of observed pixels that no tracked box explains and
/// that lies in front of the learnt background ([`unexplained_regions`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// Pixels in it.
    pub pixels: usize,
    /// Mean column and row.
    pub centroid: (f64, f64),
    /// Median observed depth, metres.
    pub depth: f64,
}

impl Region {
    /// The camera-frame point of the region's centroid at its median depth
    /// plus `behind` metres (the centre of a box lies behind its visible
    /// surface).
    pub fn point(&self, cam: &Camera, behind: f64) -> Vector3<f64> {
        let z = self.depth + behind;
        Vector3::new(
            (self.centroid.0 - cam.cx) / cam.fx * z,
            (self.centroid.1 - cam.cy) / cam.fy * z,
            z,
        )
    }
}

/// The static background as the farthest valid depth seen at each pixel
/// so far (the camera is assumed static; pixels never seen are `None`).
#[derive(Debug, Clone, Default)]
pub struct Background {
    far: Vec<f32>,
}

impl Background {
    /// Takes one observation (tracking resolution).
    pub fn update(&mut self, obs: &[f32], pixel: &PixelModel) {
        if self.far.len() != obs.len() {
            self.far = vec![0.0; obs.len()];
        }
        for (b, &y) in self.far.iter_mut().zip(obs) {
            if pixel.is_valid_observation(y as f64) && y > *b {
                *b = y;
            }
        }
    }

    /// The farthest depth seen at pixel `i` (0 if none).
    pub fn at(&self, i: usize) -> f32 {
        self.far.get(i).copied().unwrap_or(0.0)
    }
}

/// The regions (4-connected, at least `min_pixels`, largest first) of
/// pixels whose observation `y` is valid, more than `margin + k·σ(b)` in
/// front of the background `b`, and not within `k`·σ(y) of `explained`
/// (the render of the boxes that are tracked well; [`NO_SURFACE`] where
/// none).
#[allow(clippy::too_many_arguments)]
pub fn unexplained_regions(
    width: usize,
    obs: &[f32],
    explained: &[f32],
    background: &Background,
    pixel: &PixelModel,
    k: f64,
    margin: f64,
    min_pixels: usize,
) -> Vec<Region> {
    let n = obs.len();
    let height = n / width.max(1);
    let mask: Vec<bool> = (0..n)
        .map(|i| {
            let y = obs[i] as f64;
            let b = background.at(i) as f64;
            if !pixel.is_valid_observation(y) || y > b - margin - k * pixel.sigma(b) {
                return false;
            }
            let d = explained[i] as f64;
            !(d.is_finite() && (y - d).abs() <= k * pixel.sigma(y))
        })
        .collect();
    let mut seen = vec![false; n];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    let mut depths = Vec::new();
    for start in 0..n {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        depths.clear();
        let (mut su, mut sv) = (0.0, 0.0);
        while let Some(i) = stack.pop() {
            let (u, v) = (i % width, i / width);
            su += u as f64;
            sv += v as f64;
            depths.push(obs[i]);
            let mut visit = |j: usize| {
                if mask[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            };
            if u > 0 {
                visit(i - 1);
            }
            if u + 1 < width {
                visit(i + 1);
            }
            if v > 0 {
                visit(i - width);
            }
            if v + 1 < height {
                visit(i + width);
            }
        }
        let m = depths.len();
        if m < min_pixels.max(1) {
            continue;
        }
        depths.sort_by(f32::total_cmp);
        out.push(Region {
            pixels: m,
            centroid: (su / m as f64, sv / m as f64),
            depth: depths[m / 2] as f64,
        });
    }
    // Largest first; ties by position, so the order is deterministic.
    out.sort_by(|a, b| {
        b.pixels
            .cmp(&a.pixels)
            .then(a.centroid.1.total_cmp(&b.centroid.1))
            .then(a.centroid.0.total_cmp(&b.centroid.0))
    });
    out
}

/// Redraws box `object`'s pose in every particle of `states`: `center`
/// moved by N(0, σ_t²) per axis and turned by a rotation vector with
/// N(0, σ_r²) per axis, at rest. Draw `(i, c)` comes from a counter-based
/// generator keyed by `(key, i)`, so the result is deterministic.
pub fn respread(
    states: &mut [RigidState],
    object: usize,
    center: &Isometry3<f64>,
    (sigma_t, sigma_r): (f64, f64),
    key: u64,
) {
    for (i, s) in states.iter_mut().enumerate() {
        let mut rng = CounterRng::new(hash2(key, i as u64));
        let mut draw = || -> f64 { StandardNormal.sample(&mut rng) };
        let delta = Vector6::new(
            sigma_t * draw(),
            sigma_t * draw(),
            sigma_t * draw(),
            sigma_r * draw(),
            sigma_r * draw(),
            sigma_r * draw(),
        );
        let b = s.body_mut(object);
        b.pose = apply_delta(center, &delta);
        b.velocity = Vector6::zeros();
    }
}

/// The key of the re-spread of `object` after frame `frame` for `seed`.
pub fn respread_key(seed: u64, frame: usize, object: usize) -> u64 {
    hash2(
        hash2(hash2(0x10_57_7E_AC, seed), frame as u64),
        object as u64,
    )
}

/// What [`Recovery::after_frame`] did over a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecoveryCounts {
    /// (frame, box) searches seeded from an unexplained region.
    pub seeded: usize,
    /// (frame, box) re-spreads about the estimate of a lost box.
    pub widened: usize,
}

/// Detection and recovery over a run: call [`Recovery::after_frame`] once
/// after every frame's filter step, with that frame's estimate.
#[derive(Debug, Clone)]
pub struct Recovery {
    config: RecoveryConfig,
    nominal_dt: f64,
    raster: Rasterizer,
    shapes: Vec<Shape>,
    monitor: LostMonitor,
    background: Background,
    scratch: EvidenceScratch,
    explained: Vec<f32>,
    counts: RecoveryCounts,
    /// Per box: where and when (seconds) it was last confidently tracked.
    anchor: Vec<(Isometry3<f64>, f64)>,
    /// Per box: whether it has a pose (given, detected or found); empty
    /// until the first frame (then all placed unless [`Recovery::set_placed`]).
    placed: Vec<bool>,
    /// Per box never placed: frames in a row it has been confident.
    confirmed: Vec<usize>,
    acquire: AcquireConfig,
    /// The detection image's rasteriser and what the other boxes cover in
    /// it ([`SearchMethod::Detect`]).
    det_raster: Option<Rasterizer>,
    det_explained: Vec<f32>,
}

/// What [`Recovery::after_frame`] decided.
#[derive(Debug, Clone, PartialEq)]
pub struct AfterFrame {
    /// Every box's status.
    pub status: Vec<ObjectStatus>,
    /// Every box's "has a pose" flag (false: never placed yet, its pose is
    /// meaningless).
    pub placed: Vec<bool>,
    /// The log-weight correction of a mixture proposal, one per particle,
    /// to apply with [`cpf::CoordinateParticleFilter::reweight`].
    pub log_weight_correction: Option<Vec<f64>>,
}

impl Recovery {
    /// Recovery for boxes `shapes` seen by `camera` (the tracking
    /// resolution) at a nominal frame interval of `nominal_dt` seconds.
    pub fn new(
        config: RecoveryConfig,
        acquire: AcquireConfig,
        camera: &Camera,
        shapes: &[Shape],
        nominal_dt: f64,
    ) -> Result<Self, RenderError> {
        Ok(Recovery {
            nominal_dt,
            config,
            raster: Rasterizer::new(camera)?,
            shapes: shapes.to_vec(),
            monitor: LostMonitor::new(config, shapes.len()),
            background: Background::default(),
            scratch: EvidenceScratch::default(),
            explained: Vec::new(),
            counts: RecoveryCounts::default(),
            anchor: Vec::new(),
            placed: Vec::new(),
            confirmed: Vec::new(),
            acquire,
            det_raster: None,
            det_explained: Vec::new(),
        })
    }

    /// What it did so far.
    pub fn counts(&self) -> RecoveryCounts {
        self.counts
    }

    /// Scores frame `frame`'s estimate `est` against its observation `obs`
    /// and returns every box's status; with recovery enabled, also redraws
    /// the particles (`states`) of the boxes that are searched for: the
    /// lost ones, and (with [`RecoveryConfig::search_hidden`]) those
    /// without a confidence for [`RecoveryConfig::lost_after`] frames
    /// (hidden, possibly elsewhere by now). Each takes the unexplained region ([`unexplained_regions`])
    /// nearest to it in the image that is large enough for it (at least
    /// [`RecoveryConfig::region_share`] of its rendered area, rescaled to
    /// the region's depth, and at most as large as its rendered area over
    /// that share) and within reach of where it was last confidently
    /// tracked ([`RecoveryConfig::max_speed`]), if any; (box, region)
    /// pairs are taken nearest first, each box and region once. Its
    /// particles are then redrawn about the region's centre (the centroid
    /// pixel at the median depth plus the box's mean half-extent, with the
    /// box's estimated orientation) with the first spread
    /// ([`RecoveryConfig::spread`] of 1 frame), at rest; the next frame's
    /// blocks refine them. A lost box without a region is re-spread about
    /// its own estimate, with the spread growing with the frames lost, when
    /// [`RecoveryConfig::widen`] is set.
    #[allow(clippy::too_many_arguments)]
    pub fn after_frame(
        &mut self,
        frame: usize,
        time: f64,
        seed: u64,
        est: &[Isometry3<f64>],
        obs: &[f32],
        full: FullFrame<'_>,
        pixel: &PixelModel,
        states: &mut [RigidState],
    ) -> AfterFrame {
        let c = self.config;
        self.background.update(obs, pixel);
        let ev = evidence(
            &self.raster,
            &self.shapes,
            est,
            obs,
            pixel,
            c.agree_sigmas,
            &mut self.scratch,
        );
        let mut st = self.monitor.update(&ev);
        if self.anchor.is_empty() {
            self.anchor = est.iter().map(|p| (*p, time)).collect();
        }
        if self.placed.is_empty() {
            self.placed = vec![true; est.len()];
        }
        self.confirmed.resize(est.len(), 0);
        for (j, (a, (p, s))) in self.anchor.iter_mut().zip(est.iter().zip(&st)).enumerate() {
            // A box never placed is placed once it has been found
            // (confident) `lost_after` frames in a row: until then it is
            // drawn from the detector's hypotheses afresh every frame, so
            // a first guess from a sliver at the image border does not stick.
            if !self.placed[j] {
                if s.confidence.is_some_and(|v| v >= c.found_above) {
                    self.confirmed[j] += 1;
                } else {
                    self.confirmed[j] = 0;
                }
                self.placed[j] = self.confirmed[j] >= c.lost_after;
            }
            if self.placed[j] && !s.lost && s.confidence.is_some_and(|v| v >= c.found_above) {
                *a = (*p, time);
            }
        }
        // A box never placed counts as lost until it is found.
        for (s, &p) in st.iter_mut().zip(&self.placed) {
            if !p {
                s.lost = true;
                s.lost_frames = s.lost_frames.max(1);
            }
        }
        let searching: Vec<bool> = st
            .iter()
            .zip(&self.placed)
            .map(|(s, &p)| {
                !p || (c.enabled
                    && (s.lost || (c.search_hidden && s.unseen_frames >= c.lost_after)))
            })
            .collect();
        if !searching.contains(&true) {
            return AfterFrame {
                status: st,
                placed: self.placed.clone(),
                log_weight_correction: None,
            };
        }
        // What the boxes that are not searched for explain.
        self.explained.resize(obs.len(), NO_SURFACE);
        let full_rect = self.raster.full_rect();
        self.raster.clear(full_rect, &mut self.explained);
        for ((sh, p), _) in self
            .shapes
            .iter()
            .zip(est)
            .zip(&searching)
            .filter(|(_, s)| !**s)
        {
            self.raster.draw_box(sh, p, full_rect, &mut self.explained);
        }
        // Boxes never placed have no orientation to re-seed with: the
        // detector looks for them whatever the method.
        let method = if searching.iter().zip(&self.placed).any(|(s, p)| *s && !*p) {
            SearchMethod::Detect
        } else {
            c.search
        };
        let correction = match method {
            SearchMethod::Regions => {
                self.search_regions(
                    frame, time, seed, est, obs, pixel, &ev, &st, &searching, states,
                );
                None
            }
            SearchMethod::Detect => {
                self.search_detect(frame, time, seed, est, full, &st, &searching, states)
            }
        };
        AfterFrame {
            status: st,
            placed: self.placed.clone(),
            log_weight_correction: correction,
        }
    }

    /// Marks which boxes have a pose to start from (the others are
    /// searched for from the next frame on, and reported lost until found).
    pub fn set_placed(&mut self, placed: Vec<bool>) {
        self.placed = placed;
    }

    /// The detector's search ([`SearchMethod::Detect`], see the module
    /// docs): a share of each searched box's particles drawn about its
    /// hypotheses; returns the log-weight correction per particle.
    #[allow(clippy::too_many_arguments)]
    fn search_detect(
        &mut self,
        frame: usize,
        time: f64,
        seed: u64,
        est: &[Isometry3<f64>],
        full: FullFrame<'_>,
        st: &[ObjectStatus],
        searching: &[bool],
        states: &mut [RigidState],
    ) -> Option<Vec<f64>> {
        let c = self.config;
        let a = self.acquire;
        let searched: Vec<usize> = (0..est.len()).filter(|&j| searching[j]).collect();
        let shapes: Vec<Shape> = searched.iter().map(|&j| self.shapes[j]).collect();
        // The detection image, and what the other boxes cover in it.
        let k = detection_factor(full.camera, a.search_pixels);
        let dcam = full.camera.downsample(k);
        let ddepth = full.camera.downsample_image(full.depth, k);
        if self.det_raster.as_ref().is_none_or(|r| *r.camera() != dcam) {
            self.det_raster = Rasterizer::new(&dcam).ok();
        }
        let raster = self.det_raster.as_ref()?;
        self.det_explained.resize(ddepth.len(), NO_SURFACE);
        let r = raster.full_rect();
        raster.clear(r, &mut self.det_explained);
        for (j, (sh, p)) in self.shapes.iter().zip(est).enumerate() {
            if !searching[j] {
                raster.draw_box(sh, p, r, &mut self.det_explained);
            }
        }
        let mask: Vec<bool> = self.det_explained.iter().map(|d| d.is_finite()).collect();
        let detection = detect_boxes(
            &ddepth,
            &dcam,
            Some(&mask),
            &shapes,
            &a,
            hash2(respread_key(seed, frame, usize::MAX), 0xDE7EC7),
            None,
        )
        .ok()?;
        let mut correction = vec![0.0; states.len()];
        let mut drew = false;
        for (m, &j) in searched.iter().enumerate() {
            let comps = Components::of(&detection, m, a.components);
            let key = respread_key(seed, frame, j);
            if comps.is_empty() {
                if st[j].lost && c.widen && self.placed[j] {
                    let frames = st[j].lost_frames.max(st[j].unseen_frames);
                    respread(states, j, &est[j], c.spread(frames), key);
                    self.counts.widened += 1;
                }
                continue;
            }
            let since = self.anchor.get(j).map_or(0.0, |a| time - a.1) + self.nominal_dt;
            let volume = search_volume(c.max_speed, since, a.spread.0 * 10.0);
            // A box never placed has nothing worth keeping: every particle
            // is drawn about the hypotheses.
            let share = if self.placed[j] { a.share } else { 1.0 };
            for (i, s) in states.iter_mut().enumerate() {
                let mut rng = CounterRng::new(hash2(key, i as u64));
                let u: f64 = rand::RngExt::random(&mut rng);
                let b = s.body_mut(j);
                if u < share {
                    let pick =
                        (rand::RngExt::random::<u64>(&mut rng) % comps.poses.len() as u64) as usize;
                    b.pose = comps.sample(pick, a.spread, || normal(&mut rng));
                    b.velocity = Vector6::zeros();
                }
                correction[i] += log_correction(share, volume, comps.density(&b.pose, a.spread));
            }
            self.counts.seeded += 1;
            drew = true;
        }
        drew.then_some(correction)
    }

    /// The region search ([`SearchMethod::Regions`], see the module docs).
    #[allow(clippy::too_many_arguments)]
    fn search_regions(
        &mut self,
        frame: usize,
        time: f64,
        seed: u64,
        est: &[Isometry3<f64>],
        obs: &[f32],
        pixel: &PixelModel,
        ev: &[Evidence],
        st: &[ObjectStatus],
        searching: &[bool],
        states: &mut [RigidState],
    ) {
        let c = self.config;
        let cam = *self.raster.camera();
        let regions = unexplained_regions(
            cam.width as usize,
            obs,
            &self.explained,
            &self.background,
            pixel,
            c.agree_sigmas,
            c.foreground_margin,
            c.min_pixels,
        );
        // Every (box, region) pair that fits, nearest in the image first;
        // each box and each region is used once.
        let mut pairs = Vec::new();
        for j in (0..est.len()).filter(|&j| searching[j]) {
            let p = est[j].translation.vector;
            let (u, v) = if p.z > 0.0 {
                (cam.cx + cam.fx * p.x / p.z, cam.cy + cam.fy * p.y / p.z)
            } else {
                (cam.cx, cam.cy)
            };
            let half = self.shapes[j].half_extents();
            let behind = (half.x + half.y + half.z) / 3.0;
            let (anchor, since) = self.anchor[j];
            let reach = c.max_speed * ((time - since).max(0.0) + self.nominal_dt);
            for (r, reg) in regions.iter().enumerate() {
                let scale = if p.z > 0.0 { p.z / reg.depth } else { 1.0 };
                let expected = (ev[j].drawn as f64 * scale * scale).max(1.0);
                let size = reg.pixels as f64;
                let near = (reg.point(&cam, behind) - anchor.translation.vector).norm() <= reach;
                if near && size >= c.region_share * expected && size * c.region_share <= expected {
                    let d2 = (reg.centroid.0 - u).powi(2) + (reg.centroid.1 - v).powi(2);
                    pairs.push((d2, j, r));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut region_of: Vec<Option<usize>> = vec![None; est.len()];
        let mut claimed = vec![false; regions.len()];
        for &(_, j, r) in &pairs {
            if region_of[j].is_none() && !claimed[r] {
                region_of[j] = Some(r);
                claimed[r] = true;
            }
        }
        for j in (0..est.len()).filter(|&j| searching[j]) {
            let frames = st[j].lost_frames.max(st[j].unseen_frames);
            let key = respread_key(seed, frame, j);
            if let Some(r) = region_of[j] {
                let half = self.shapes[j].half_extents();
                let behind = (half.x + half.y + half.z) / 3.0;
                let center = Isometry3::from_parts(
                    Translation3::from(regions[r].point(&cam, behind)),
                    est[j].rotation,
                );
                respread(states, j, &center, c.spread(1), key);
                self.counts.seeded += 1;
            } else if st[j].lost && c.widen {
                respread(states, j, &est[j], c.spread(frames), key);
                self.counts.widened += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use depth_render::Camera;

    fn cam() -> Camera {
        Camera::KINECT_V1.downsample(8)
    }

    fn cube() -> Shape {
        Shape::Box {
            size: [0.15, 0.15, 0.15],
        }
    }

    /// A wall at `wall` metres with `shapes` at `poses` in front, rendered.
    fn observe(shapes: &[Shape], poses: &[Isometry3<f64>], wall: f64) -> Vec<f32> {
        let c = cam();
        let r = Rasterizer::new(&c).unwrap();
        let mut all = shapes.to_vec();
        let mut ps = poses.to_vec();
        all.push(Shape::Box {
            size: [6.0, 6.0, 0.1],
        });
        ps.push(Isometry3::translation(0.0, 0.0, wall + 0.05));
        let mut d = vec![0.0; c.pixel_count()];
        r.render(&all, &ps, &mut d).unwrap();
        d
    }

    #[test]
    fn pixels_are_classified_by_the_band() {
        let px = PixelModel::default();
        let y = 1.0;
        let band = 3.0 * px.sigma(y);
        let mut e = Evidence::default();
        e.add(&px, y, y - 0.5 * band, 3.0); // agrees
        e.add(&px, y, y + 0.9 * band, 3.0); // agrees
        e.add(&px, y, y - 1.1 * band, 3.0); // seen through: behind
        e.add(&px, y, y + 1.1 * band, 3.0); // observed in front: occluded
        assert_eq!((e.agree, e.behind, e.front), (2, 1, 1));
        assert_eq!(e.confidence(3), Some(2.0 / 3.0));
        // Occluded pixels do not count towards the minimum.
        assert_eq!(e.confidence(4), None);
        assert_eq!(Evidence::default().confidence(0), None);
    }

    #[test]
    fn confidence_of_a_right_a_wrong_and_a_hidden_estimate() {
        let c = cam();
        let r = Rasterizer::new(&c).unwrap();
        let px = PixelModel::default();
        let shapes = [cube()];
        let truth = Isometry3::translation(0.0, 0.0, 1.2);
        let obs = observe(&shapes, &[truth], 2.0);
        let mut scratch = EvidenceScratch::default();
        let mut conf = |p: Isometry3<f64>, obs: &[f32]| {
            evidence(&r, &shapes, &[p], obs, &px, 3.0, &mut scratch)[0]
        };
        // At the truth every own pixel agrees.
        let e = conf(truth, &obs);
        assert!(e.agree > 20 && e.behind == 0 && e.front == 0, "{e:?}");
        assert_eq!(e.drawn, e.agree);
        assert_eq!(e.confidence(8), Some(1.0));
        // 30 cm to the side the camera sees the wall through it.
        let e = conf(Isometry3::translation(0.3, 0.0, 1.2), &obs);
        assert_eq!(e.agree, 0, "{e:?}");
        assert_eq!(e.confidence(8), Some(0.0));
        // Half a box width off: some of each.
        let v = conf(Isometry3::translation(0.075, 0.0, 1.2), &obs)
            .confidence(8)
            .unwrap();
        assert!(v > 0.3 && v < 0.7, "{v}");
        // Behind something untracked and nearer: no evidence either way.
        let screen = Shape::Box {
            size: [1.0, 1.0, 0.02],
        };
        let hidden = observe(
            &[cube(), screen],
            &[truth, Isometry3::translation(0.0, 0.0, 0.8)],
            2.0,
        );
        let e = conf(truth, &hidden);
        assert!(e.front > 20 && e.agree == 0 && e.behind == 0, "{e:?}");
        assert_eq!(e.confidence(8), None);
    }

    #[test]
    fn a_box_hidden_by_another_tracked_box_has_no_own_pixels() {
        let c = cam();
        let r = Rasterizer::new(&c).unwrap();
        let px = PixelModel::default();
        let shapes = [cube(), cube()];
        let poses = [
            Isometry3::translation(0.0, 0.0, 1.0),
            Isometry3::translation(0.0, 0.0, 1.5),
        ];
        let obs = observe(&shapes, &poses, 2.0);
        let mut scratch = EvidenceScratch::default();
        let e = evidence(&r, &shapes, &poses, &obs, &px, 3.0, &mut scratch);
        assert_eq!(e[0].confidence(8), Some(1.0));
        // The far one is drawn but covered by the near one: none of its
        // pixels is its own, so none is classified.
        assert!(e[1].drawn > 0);
        assert_eq!((e[1].agree, e[1].behind, e[1].front), (0, 0, 0));
    }

    fn ev(agree: usize, behind: usize) -> Evidence {
        Evidence {
            agree,
            behind,
            front: 0,
            drawn: agree + behind,
        }
    }

    #[test]
    fn lost_after_a_run_of_low_frames_and_found_when_confident() {
        let cfg = RecoveryConfig::default();
        assert_eq!(
            (cfg.lost_after, cfg.lost_below, cfg.found_above),
            (3, 0.5, 0.7)
        );
        let mut m = LostMonitor::new(cfg, 1);
        let good = ev(30, 0);
        let bad = ev(2, 28);
        let unseen = Evidence::default();
        let seq = [
            good,
            bad,
            bad,
            good, // a run of 2 is not enough, reset by good
            bad,
            unseen,
            bad,        // frames without confidence do not reset
            bad,        // the third low frame: lost
            ev(18, 12), // 0.6: not yet found, still lost
            unseen,
            good,
            good,
        ];
        let lost: Vec<bool> = seq.iter().map(|e| m.update(&[*e])[0].lost).collect();
        assert_eq!(
            lost,
            [
                false, false, false, false, false, false, false, true, true, true, false, false
            ]
        );
        let mut m = LostMonitor::new(cfg, 1);
        let st: Vec<ObjectStatus> = [bad, bad, bad, bad, unseen, unseen]
            .iter()
            .map(|e| m.update(&[*e])[0])
            .collect();
        assert_eq!(
            st.iter().map(|s| s.lost_frames).collect::<Vec<_>>(),
            [0, 0, 1, 2, 3, 4]
        );
        assert_eq!(
            st.iter().map(|s| s.unseen_frames).collect::<Vec<_>>(),
            [0, 0, 0, 0, 1, 2]
        );
        assert_eq!(st[4].confidence, None);
    }

    #[test]
    fn an_unexplained_box_in_front_of_the_background_is_one_region() {
        let c = cam();
        let r = Rasterizer::new(&c).unwrap();
        let px = PixelModel::default();
        let w = c.width as usize;
        let empty = observe(&[], &[], 2.0);
        let mut bg = Background::default();
        bg.update(&empty, &px);
        let truth = Isometry3::translation(0.2, -0.1, 1.2);
        let obs = observe(&[cube()], &[truth], 2.0);
        bg.update(&obs, &px);
        let nothing = vec![NO_SURFACE; obs.len()];
        let regions = unexplained_regions(w, &obs, &nothing, &bg, &px, 3.0, 0.05, 8);
        assert_eq!(regions.len(), 1, "{regions:?}");
        let reg = regions[0];
        // Its centre lies within 2 cm of the cube's centre, 7.5 cm behind
        // the front face.
        let p = reg.point(&c, 0.075);
        assert!((p - truth.translation.vector).norm() < 0.02, "{p} {reg:?}");
        // Explained by a tracked box at the truth: nothing left.
        let mut explained = vec![NO_SURFACE; obs.len()];
        r.render(&[cube()], &[truth], &mut explained).unwrap();
        assert!(unexplained_regions(w, &obs, &explained, &bg, &px, 3.0, 0.05, 8).is_empty());
        // The background itself is never a region.
        assert!(unexplained_regions(w, &empty, &nothing, &bg, &px, 3.0, 0.05, 1).is_empty());
        // Nor is anything before the background is known there.
        let fresh = Background::default();
        assert!(unexplained_regions(w, &obs, &nothing, &fresh, &px, 3.0, 0.05, 1).is_empty());
    }

    #[test]
    fn respread_moves_only_its_box_and_is_keyed() {
        let poses = [
            Isometry3::translation(0.0, 0.0, 1.0),
            Isometry3::translation(0.3, 0.0, 1.0),
        ];
        let mut a = vec![RigidState::at_rest(&poses); 50];
        let mut b = a.clone();
        let center = Isometry3::translation(-0.2, 0.1, 1.3);
        respread(&mut a, 1, &center, (0.02, 0.1), respread_key(7, 3, 1));
        respread(&mut b, 1, &center, (0.02, 0.1), respread_key(7, 3, 1));
        assert_eq!(a, b);
        assert!(a.iter().all(|s| *s.pose(0) == poses[0]));
        let n = a.len() as f64;
        let mean: Vector3<f64> = a
            .iter()
            .map(|s| s.pose(1).translation.vector)
            .sum::<Vector3<f64>>()
            / n;
        assert!((mean - center.translation.vector).norm() < 0.015, "{mean}");
        let var = a
            .iter()
            .map(|s| (s.pose(1).translation.x - center.translation.x).powi(2))
            .sum::<f64>()
            / n;
        assert!((var.sqrt() - 0.02).abs() < 0.008, "{}", var.sqrt());
        assert!(a.iter().all(|s| s.bodies()[1].velocity == Vector6::zeros()));
        let mut c = vec![RigidState::at_rest(&poses); 50];
        respread(&mut c, 1, &center, (0.02, 0.1), respread_key(7, 4, 1));
        assert_ne!(a, c);
    }

    #[test]
    fn validation_names_the_flag() {
        let bad = RecoveryConfig {
            found_above: 0.3,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "recover-found");
        let bad = RecoveryConfig {
            agree_sigmas: f64::NAN,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "recover-sigmas");
        let bad = RecoveryConfig {
            lost_after: 0,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "recover-after");
        assert!(RecoveryConfig::default().validate().is_ok());
        let c = RecoveryConfig::default();
        assert_eq!(c.spread(1), (c.spread_translation, c.spread_rotation));
        assert_eq!(
            c.spread(10_000),
            (c.max_spread_translation, c.max_spread_rotation)
        );
    }
}
