//! Finer observations where a robot's links are small.
//!
//! At the tracking resolution (80×60 by default) a finger of a hand 1.4 m
//! from the camera covers a few pixels, so the depth says little about the
//! hand's joints. This module picks the robot groups whose links are small
//! in the image ([`FineRegions::select`]: every box a group's joints move
//! covers at most [`FineConfig::max_area`] tracking pixels in the first
//! frame — the hands of the two-arm robot,
//! not its arms, whose joints move the hands too) and, every frame, places
//! a region about each from the previous estimate ([`FineRegions::views`]):
//! the boxes' projected bounding rectangle, grown by
//! [`FineConfig::margin`] of its size on every side, observed at a finer
//! resolution ([`FineConfig::downsample`]). The model scores each region
//! as a view of its own ([`crate::depth_model::ViewSpec`]) besides the
//! whole image.
//!
//! **Weighting.** A region's pixels are in the whole image too. The
//! region's log-likelihood is weighted by the ratio of its pixel's area to
//! a tracking pixel's, `(fine downsample / tracking downsample)²`
//! ([`FineConfig::weight`] unset, the default): the region then carries as
//! much evidence as the tracking pixels it covers, so the hand's pixels
//! count twice their area's share — once coarse, once fine — rather than
//! `(tracking / fine)²` times, which would let a hand of a few hundred
//! fine pixels outvote the arm's few hundred coarse ones. The finer
//! pixels sharpen where the likelihood says a finger is, not how much it
//! counts.

use depth_render::{Camera, Shape};
use nalgebra::{Isometry3, Point3};

use crate::articulated::Articulated;
use crate::depth_model::ViewSpec;

/// Whether the finer regions are used (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FineMode {
    /// The whole image at the tracking resolution only.
    #[default]
    Off,
    /// A finer region about every robot group whose links are small.
    Auto,
}

impl std::fmt::Display for FineMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FineMode::Off => "off",
            FineMode::Auto => "auto",
        })
    }
}

impl std::str::FromStr for FineMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "off" => Ok(FineMode::Off),
            "auto" => Ok(FineMode::Auto),
            other => Err(format!("{other:?} is not off or auto")),
        }
    }
}

/// The finer regions' settings (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FineConfig {
    /// Whether regions are used.
    pub mode: FineMode,
    /// The regions' downsampling of the full image (0: a quarter of the
    /// tracking downsample, at least 1; 8 → 2, i.e. 320×240 pixels from
    /// 640×480).
    pub downsample: u32,
    /// The factor of a region's log-likelihood (`None`: the area ratio
    /// `(downsample / tracking downsample)²`).
    pub weight: Option<f64>,
    /// A group is refined when each box its joints move covers at most
    /// this many tracking pixels (bounding rectangle) in the first frame;
    /// its region holds those boxes and the links the joints hang from.
    pub max_area: f64,
    /// The region about a group's boxes grows by this share of its width
    /// and height on every side.
    pub margin: f64,
}

impl Default for FineConfig {
    fn default() -> Self {
        FineConfig {
            mode: FineMode::Off,
            downsample: 0,
            weight: None,
            max_area: 40.0,
            margin: 0.25,
        }
    }
}

impl FineConfig {
    /// The regions' downsampling for tracking downsample `tracking`.
    pub fn downsample_for(&self, tracking: u32) -> u32 {
        match self.downsample {
            0 => (tracking / 4).max(1),
            k => k,
        }
    }

    /// A region's log-likelihood factor for tracking downsample `tracking`.
    pub fn weight_for(&self, tracking: u32) -> f64 {
        self.weight.unwrap_or_else(|| {
            let r = self.downsample_for(tracking) as f64 / tracking.max(1) as f64;
            r * r
        })
    }

    /// Checks the settings; the error names the setting.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if let Some(w) = self.weight
            && !(w.is_finite() && w > 0.0)
        {
            return Err(("fine-weight", format!("{w} is not a finite number > 0")));
        }
        if !(self.max_area.is_finite() && self.max_area > 0.0) {
            return Err((
                "fine-max-area",
                format!("{} is not a finite number > 0", self.max_area),
            ));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err((
                "fine-margin",
                format!("{} is not a finite number ≥ 0", self.margin),
            ));
        }
        Ok(())
    }
}

/// One refined group: its name and the scene boxes its region covers.
#[derive(Debug, Clone, PartialEq)]
pub struct FineGroup {
    /// `robot/group`, e.g. `two_arm/left_hand`.
    pub name: String,
    /// Indices into the scene's boxes ([`Scene::shapes`] order).
    pub boxes: Vec<usize>,
}

/// The groups refined in a run (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct FineRegions {
    groups: Vec<FineGroup>,
}

/// The bounding rectangle `(x0, y0, x1, y1)` (pixels, continuous) of
/// `shape` at `pose` seen by `camera`, or `None` when a corner is not in
/// front of the camera.
fn projected_rect(camera: &Camera, shape: &Shape, pose: &Isometry3<f64>) -> Option<[f64; 4]> {
    let h = shape.half_extents();
    let mut r = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for k in 0..8 {
        let s = |bit: usize| if k & bit == 0 { -1.0 } else { 1.0 };
        let p = pose * Point3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z);
        if p.z.is_nan() || p.z <= 1e-3 {
            return None;
        }
        let q = camera.project(&p);
        r = [r[0].min(q.x), r[1].min(q.y), r[2].max(q.x), r[3].max(q.y)];
    }
    Some(r)
}

impl FineRegions {
    /// No regions.
    pub fn none() -> Self {
        FineRegions::default()
    }

    /// The groups of `robots` whose boxes are small at `poses` seen by
    /// `camera` (the tracking camera): see the module docs. `poses` are the
    /// first poses of every box of a scene whose first `free_boxes` boxes
    /// are free (the [`crate::scene::Scene`] order: free boxes, then the
    /// robots' boxes); the groups' box indices are in that order. None when
    /// `config.mode` is off.
    pub fn select(
        robots: &Articulated,
        free_boxes: usize,
        poses: &[Isometry3<f64>],
        camera: &Camera,
        config: &FineConfig,
    ) -> Self {
        if config.mode == FineMode::Off {
            return FineRegions::none();
        }
        let shapes = robots.shapes();
        let area = |b: usize| {
            projected_rect(camera, &shapes[b - free_boxes], &poses[b])
                .map(|r| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0))
        };
        let mut groups = Vec::new();
        for (t, tree) in robots.trees().iter().enumerate() {
            let offset = free_boxes + robots.tree_boxes(t).start;
            for g in tree.groups() {
                // What the group's joints move (judged small or not), and
                // the links they hang from (in the region too: a hand's
                // palm between its fingers).
                let (mut moved, mut boxes) = (Vec::new(), Vec::new());
                for &j in &g.joints {
                    for r in tree.joint_moved_boxes(j) {
                        moved.extend(r.clone().map(|b| b + offset));
                    }
                    let parent = &tree.links()[tree.joints()[j].parent];
                    boxes.extend(parent.boxes.clone().map(|b| b + offset));
                }
                let small = !moved.is_empty()
                    && moved
                        .iter()
                        .all(|&b| area(b).is_some_and(|a| a <= config.max_area));
                boxes.extend(moved);
                boxes.sort_unstable();
                boxes.dedup();
                if small {
                    groups.push(FineGroup {
                        name: format!("{}/{}", tree.name(), g.name),
                        boxes,
                    });
                }
            }
        }
        FineRegions { groups }
    }

    /// The refined groups.
    pub fn groups(&self) -> &[FineGroup] {
        &self.groups
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// The frame's views: for each group with a box in front of the
    /// camera, the region about its boxes at `poses` (every scene box's
    /// pose, the previous estimate) in `full_camera`'s image, at the
    /// regions' resolution, observed in `full_depth` (the full-resolution
    /// frame). A region lies on the finer pixel grid (its corner a
    /// multiple of the downsampling), inside the image, at least 2×2.
    pub fn views(
        &self,
        shapes: &[Shape],
        poses: &[Isometry3<f64>],
        full_camera: &Camera,
        full_depth: &[f32],
        tracking_downsample: u32,
        config: &FineConfig,
    ) -> Vec<ViewSpec> {
        let k = config.downsample_for(tracking_downsample) as i64;
        let weight = config.weight_for(tracking_downsample);
        let (w, h) = (full_camera.width as i64, full_camera.height as i64);
        let mut views = Vec::new();
        for g in &self.groups {
            let mut r: Option<[f64; 4]> = None;
            for &b in &g.boxes {
                if let Some(q) = projected_rect(full_camera, &shapes[b], &poses[b]) {
                    r = Some(match r {
                        None => q,
                        Some(p) => [
                            p[0].min(q[0]),
                            p[1].min(q[1]),
                            p[2].max(q[2]),
                            p[3].max(q[3]),
                        ],
                    });
                }
            }
            let Some([x0, y0, x1, y1]) = r else { continue };
            let (mx, my) = ((x1 - x0) * config.margin, (y1 - y0) * config.margin);
            let clamp = |v: f64, hi: i64| (v.floor() as i64).clamp(0, hi);
            // Corner on the finer grid; far corner inclusive.
            let gx0 = clamp(x0 - mx, w - 1) / k * k;
            let gy0 = clamp(y0 - my, h - 1) / k * k;
            let gx1 = clamp(x1 + mx, w - 1);
            let gy1 = clamp(y1 + my, h - 1);
            let (cols, rows) = ((gx1 - gx0) / k + 1, (gy1 - gy0) / k + 1);
            if cols < 2 || rows < 2 {
                continue;
            }
            let kf = k as f64;
            let camera = Camera {
                width: cols as u32,
                height: rows as u32,
                fx: full_camera.fx / kf,
                fy: full_camera.fy / kf,
                cx: (full_camera.cx - gx0 as f64) / kf,
                cy: (full_camera.cy - gy0 as f64) / kf,
            };
            let mut depth = Vec::with_capacity((cols * rows) as usize);
            let mut parent = Vec::with_capacity((cols * rows) as usize);
            let d = tracking_downsample.max(1) as i64;
            let coarse_w = (w + d - 1) / d;
            for row in 0..rows {
                let y = gy0 + row * k;
                let base = (y * w + gx0) as usize;
                depth.extend((0..cols as usize).map(|c| full_depth[base + c * k as usize]));
                // The tracking pixel (d·col, d·row) nearest below and left.
                parent.extend((0..cols).map(|c| ((y / d) * coarse_w + (gx0 + c * k) / d) as u32));
            }
            views.push(ViewSpec {
                camera,
                depth,
                weight,
                parent,
            });
        }
        views
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse_and_print() {
        for m in [FineMode::Off, FineMode::Auto] {
            assert_eq!(m.to_string().parse::<FineMode>(), Ok(m));
        }
        assert!("on".parse::<FineMode>().is_err());
    }

    #[test]
    fn weights_match_the_pixel_areas() {
        let c = FineConfig::default();
        assert_eq!(c.downsample_for(8), 2);
        assert_eq!(c.downsample_for(2), 1);
        assert!((c.weight_for(8) - 1.0 / 16.0).abs() < 1e-15);
        let c = FineConfig {
            downsample: 4,
            ..FineConfig::default()
        };
        assert!((c.weight_for(8) - 0.25).abs() < 1e-15);
        let c = FineConfig {
            weight: Some(0.5),
            ..FineConfig::default()
        };
        assert_eq!(c.weight_for(8), 0.5);
        let bad = FineConfig {
            weight: Some(f64::NAN),
            ..FineConfig::default()
        };
        assert_eq!(bad.validate().unwrap_err().0, "fine-weight");
    }

    /// A region's camera sees the full camera's pixel `(x0 + k·c, y0 + k·r)`
    /// at its pixel `(c, r)`, and its depth is that pixel's.
    #[test]
    fn a_region_is_the_full_image_cropped_and_downsampled() {
        let full = Camera::KINECT_V1;
        let shapes = vec![Shape::Box {
            size: [0.1, 0.1, 0.1],
        }];
        let pose = Isometry3::translation(0.1, -0.05, 1.2);
        let regions = FineRegions {
            groups: vec![FineGroup {
                name: "r/hand".into(),
                boxes: vec![0],
            }],
        };
        let (w, h) = (full.width as usize, full.height as usize);
        let depth: Vec<f32> = (0..w * h).map(|i| i as f32).collect();
        let cfg = FineConfig::default();
        let views = regions.views(&shapes, &[pose], &full, &depth, 8, &cfg);
        assert_eq!(views.len(), 1);
        let v = &views[0];
        assert_eq!(v.weight, 1.0 / 16.0);
        let cam = v.camera;
        assert_eq!(v.depth.len(), (cam.width * cam.height) as usize);
        // The box's centre projects to the same place in both cameras.
        let c = Point3::new(0.1, -0.05, 1.2);
        let (pf, pv) = (full.project(&c), cam.project(&c));
        let (x0, y0) = (pf.x - 2.0 * pv.x, pf.y - 2.0 * pv.y);
        assert!((x0 - x0.round()).abs() < 1e-9 && (x0.round() as i64) % 2 == 0);
        for (r, c) in [(0usize, 0usize), (3, 5), (cam.height as usize - 1, 1)] {
            let full_i = (y0.round() as usize + 2 * r) * w + x0.round() as usize + 2 * c;
            assert_eq!(v.depth[r * cam.width as usize + c], full_i as f32);
        }
        // The region holds the box with its margin.
        assert!(pv.x > 2.0 && pv.y > 2.0);
        assert!(pv.x < cam.width as f64 - 2.0 && pv.y < cam.height as f64 - 2.0);
    }

    #[test]
    fn the_two_arm_robot_refines_its_hands_not_its_arms() {
        let (scene, poses, cam) = crate::test_scene::two_arm_scene_for_fine();
        let cfg = FineConfig {
            mode: FineMode::Auto,
            ..FineConfig::default()
        };
        let regions = FineRegions::select(scene.robots(), scene.box_count(), &poses, &cam, &cfg);
        let names: Vec<&str> = regions.groups().iter().map(|g| g.name.as_str()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
        assert!(names.iter().all(|n| n.ends_with("hand")), "{names:?}");
        let off = FineRegions::select(
            scene.robots(),
            scene.box_count(),
            &poses,
            &cam,
            &FineConfig::default(),
        );
        assert!(off.is_empty());
    }
}
