//! What tracking robots needs beyond boxes: the CPF blocks of their joint
//! coordinates ([`joint_blocks`], [`scene_blocks`]) and their accuracy
//! against ground truth ([`JointMetrics`]: the RMSE per joint coordinate,
//! pooled over the rotational ones, and the end-effector error — every
//! named point whose name ends in `palm_centre`, else every named point).
//!
//! The tracking loop is [`crate::stream`]'s, shared by every scene
//! ([`crate::track::track_sequence`] and [`crate::track::track_frames`]
//! keep every frame); scenes with robots run it with the model of a
//! [`Scene`](crate::scene::Scene) (`DepthModel<`[`Scene`](crate::scene::Scene)`>`:
//! the free boxes' poses and the robots' joint coordinates in one state,
//! every link and box scored by one likelihood). The estimate of a frame is
//! the importance-weighted mean of each free box's pose and of the joint
//! vector ([`Scene::mean`](crate::scene::Scene::mean)), with the link poses
//! forward kinematics gives for it; free boxes beside robots are scored as
//! in box scenes, the links counted as occluders.

use crate::articulated::{Articulated, JointBlocks};
use crate::config::BoxBlocks;
use crate::config::{BlockKind, FilterKind, TrackConfig, TrackError};
use crate::depth_model::ModelError;

/// Error of one joint coordinate or one end effector over a run.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedError {
    /// `robot/joint` or `robot/point`.
    pub name: String,
    /// Root mean square error: radians for rotational coordinates, metres
    /// for linear ones and points.
    pub rmse: f64,
    /// Whether it is a rotational coordinate.
    pub angular: bool,
}

/// Accuracy of a robot track against ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMetrics {
    /// RMSE per joint coordinate, scene order.
    pub joints: Vec<NamedError>,
    /// RMSE over every rotational coordinate and frame, radians.
    pub joint_rmse_rad: f64,
    /// Position RMSE per end effector, metres.
    pub end_effectors: Vec<NamedError>,
    /// Position RMSE over every end effector and frame, metres (`None`
    /// without named points).
    pub ee_rmse_m: Option<f64>,
    /// Frames scored.
    pub frames: usize,
}

/// The CPF blocks `config` asks for on the robots of a scene.
pub fn joint_blocks(config: &TrackConfig) -> Result<JointBlocks, TrackError> {
    Ok(match (config.filter, config.blocks) {
        (FilterKind::Pf, _) => JointBlocks::Single,
        (FilterKind::Cpf, BlockKind::Coordinate) => JointBlocks::Coordinate,
        (FilterKind::Cpf, BlockKind::Limb) => JointBlocks::Limb,
        (FilterKind::Cpf, BlockKind::Coupled) => JointBlocks::Coupled,
        (FilterKind::Cpf, BlockKind::Object) => JointBlocks::Object,
        (FilterKind::Cpf, BlockKind::Split) => {
            return Err(TrackError::setting(
                "blocks",
                "split blocks are for boxes; robots take coordinate, limb, coupled or object",
            ));
        }
    })
}

/// The split of a scene's boxes and robots into blocks for `config`:
/// `None` for the PF; per coordinate (boxes) and per joint (robots), per
/// box and per limb, or per box and per robot.
pub fn scene_blocks(config: &TrackConfig) -> Result<Option<(BoxBlocks, JointBlocks)>, TrackError> {
    let joints = joint_blocks(config)?;
    Ok(match joints {
        JointBlocks::Single => None,
        JointBlocks::Coordinate | JointBlocks::Coupled => Some((BoxBlocks::Coordinate, joints)),
        JointBlocks::Limb | JointBlocks::Object => Some((BoxBlocks::Object, joints)),
    })
}

/// Scores estimated joint vectors `est` against `gt` (frames from `from`
/// on; both one joint vector per frame of `kin`'s scene): a
/// [`JointMetricsAccumulator`] fed every frame.
pub fn joint_metrics(
    kin: &Articulated,
    est: &[Vec<f64>],
    gt: &[Vec<f64>],
    from: usize,
) -> Result<JointMetrics, TrackError> {
    let mut acc = JointMetricsAccumulator::new(kin);
    for (f, (e, g)) in est.iter().zip(gt).enumerate().skip(from) {
        acc.add_frame(f, e, g)?;
    }
    acc.finish()
}

/// Running sums of a robot track's squared errors, frame by frame, for
/// [`JointMetrics`]: what a streaming run keeps instead of every estimate.
#[derive(Debug, Clone)]
pub struct JointMetricsAccumulator {
    kin: Articulated,
    names: Vec<String>,
    angular: Vec<bool>,
    /// End effectors: (tree, point index) pairs.
    ees: Vec<(usize, usize)>,
    sq: Vec<f64>,
    ee_sq: Vec<f64>,
    frames: usize,
}

impl JointMetricsAccumulator {
    /// An empty accumulator for the robots `kin` (joint names, which
    /// coordinates are rotational, and the end effectors: every named point
    /// ending in `palm_centre`, else every named point, per tree).
    pub fn new(kin: &Articulated) -> Self {
        let d = kin.dof();
        let mut angular = vec![false; d];
        let mut names = Vec::with_capacity(d);
        let mut ees = Vec::new();
        for (t, tree) in kin.trees().iter().enumerate() {
            let r = kin.tree_coordinates(t);
            for (c, name) in tree.coordinate_names().iter().enumerate() {
                let j = tree.coordinate_joints()[c];
                let first = tree.joint_coordinates(j).start;
                angular[r.start + c] = match tree.joints()[j].motion {
                    robot::Motion::Revolute(_) => true,
                    robot::Motion::Free => c - first >= 3,
                    robot::Motion::Prismatic(_) | robot::Motion::Fixed => false,
                };
                names.push(format!("{}/{name}", tree.name()));
            }
            let palms: Vec<usize> = (0..tree.points().len())
                .filter(|&p| tree.points()[p].name.ends_with("palm_centre"))
                .collect();
            let points = if palms.is_empty() {
                (0..tree.points().len()).collect()
            } else {
                palms
            };
            ees.extend(points.into_iter().map(|p| (t, p)));
        }
        JointMetricsAccumulator {
            kin: kin.clone(),
            names,
            angular,
            ee_sq: vec![0.0; ees.len()],
            ees,
            sq: vec![0.0; d],
            frames: 0,
        }
    }

    /// Adds frame `frame`'s estimated joint vector `est` against the truth
    /// `gt` (errors name the frame of an impossible truth).
    pub fn add_frame(&mut self, frame: usize, est: &[f64], gt: &[f64]) -> Result<(), TrackError> {
        let kin = &self.kin;
        let circular = kin.circular();
        for c in 0..kin.dof() {
            self.sq[c] += crate::articulated::joint_difference(est[c], gt[c], circular[c]).powi(2);
        }
        let se = kin.state_at(est)?;
        let sg = kin
            .state_at(gt)
            .map_err(|err| TrackError::frame_input_because("ground_truth", frame, err))?;
        for (acc, &(t, p)) in self.ee_sq.iter_mut().zip(&self.ees) {
            let links = kin.tree_links(t);
            let tree = &kin.trees()[t];
            let a = tree
                .point_position(p, &se.link_poses()[links.clone()])
                .map_err(ModelError::from)?;
            let b = tree
                .point_position(p, &sg.link_poses()[links])
                .map_err(ModelError::from)?;
            *acc += (a - b).norm_squared();
        }
        self.frames += 1;
        Ok(())
    }

    /// The metrics over the frames added (an error naming `metrics-from`
    /// when there were none).
    pub fn finish(self) -> Result<JointMetrics, TrackError> {
        let JointMetricsAccumulator {
            kin,
            names,
            angular,
            ees,
            sq,
            ee_sq,
            frames,
        } = self;
        if frames == 0 {
            return Err(TrackError::setting(
                "metrics-from",
                "no frame left to score",
            ));
        }
        let d = kin.dof();
        let n = frames as f64;
        let joints: Vec<NamedError> = (0..d)
            .map(|c| NamedError {
                name: names[c].clone(),
                rmse: (sq[c] / n).sqrt(),
                angular: angular[c],
            })
            .collect();
        let rot: Vec<f64> = (0..d).filter(|&c| angular[c]).map(|c| sq[c]).collect();
        let joint_rmse_rad = if rot.is_empty() {
            0.0
        } else {
            (rot.iter().sum::<f64>() / (n * rot.len() as f64)).sqrt()
        };
        let end_effectors: Vec<NamedError> = ees
            .iter()
            .zip(&ee_sq)
            .map(|(&(t, p), s)| NamedError {
                name: format!(
                    "{}/{}",
                    kin.trees()[t].name(),
                    kin.trees()[t].points()[p].name
                ),
                rmse: (s / n).sqrt(),
                angular: false,
            })
            .collect();
        let ee_rmse_m =
            (!ees.is_empty()).then(|| (ee_sq.iter().sum::<f64>() / (n * ees.len() as f64)).sqrt());
        Ok(JointMetrics {
            joints,
            joint_rmse_rad,
            end_effectors,
            ee_rmse_m,
            frames,
        })
    }
}

#[cfg(test)]
mod tests {
    //! Bounds: at 80×60 (f = 72.5 px) one pixel spans 16.5 mm at the
    //! chain's 1.2 m and 24–30 mm at the two arms' 1.7–2.1 m. On ideal depth
    //! a held track is sub-pixel at the link ends: for a link of length
    //! ℓ, an angle error θ moves its far end by ℓ·θ, so one pixel at the end
    //! of the chain's 14 cm links is ≈ 7°; a lost joint drifts by tens of
    //! degrees within a second (the motion is up to 0.9 rad/s). The bounds
    //! below are half a pixel's worth or less, far from a lost track.
    use super::*;
    use crate::process::JointProcessConfig;
    use crate::stream::{GroundTruth, TrackScene};
    use crate::synthetic::{joint_motion, render_depth};
    use crate::test_scene::{chain, two_arm};
    use crate::track::ScoringKind;
    use crate::track::{TrackResult, track_frames};
    use depth_render::visibility::VisibilityCheck;
    use depth_render::{Camera, Shape};
    use nalgebra::Isometry3;
    use robot::KinematicTree;
    use sequence::InMemoryFrames;
    use std::borrow::Cow;

    /// A scene of `tree` alone with its true joint motion, at 30 Hz.
    struct Case {
        scene: TrackScene,
        gt: Vec<Vec<f64>>,
        gt_poses: Option<Vec<Vec<Isometry3<f64>>>>,
        times: Vec<f64>,
    }

    fn scene(tree: KinematicTree, frames: usize, seed: u64) -> (Case, Articulated) {
        let kin = Articulated::new(vec![tree.clone()], JointProcessConfig::default()).unwrap();
        let q0 = kin.initial_q();
        let gt = joint_motion(&kin, &q0, frames, 30.0, 0.3, seed);
        let scene = TrackScene {
            camera: Camera::KINECT_V1,
            box_names: Vec::new(),
            box_shapes: Vec::new(),
            initial_poses: Vec::new(),
            robots: vec![tree],
            initial_q: q0,
        };
        let times = (0..frames).map(|i| i as f64 / 30.0).collect();
        let case = Case {
            scene,
            gt,
            gt_poses: None,
            times,
        };
        (case, kin)
    }

    /// Tracks `case` on the frames `render(f)` gives.
    fn track_case(
        case: &Case,
        render: impl Fn(usize) -> Vec<f32>,
        cfg: &TrackConfig,
    ) -> Result<TrackResult, TrackError> {
        let depths = (0..case.times.len()).map(render).collect();
        let frames = InMemoryFrames::new(case.scene.camera, case.times.clone(), depths).unwrap();
        let truth = GroundTruth {
            poses: case.gt_poses.as_deref(),
            joints: Some(Cow::Borrowed(&case.gt)),
        };
        track_frames(&frames, &case.scene, &truth, cfg, &mut |_, _| {})
    }

    fn run(case: &Case, kin: &Articulated, cfg: &TrackConfig) -> TrackResult {
        let cam = case.scene.camera;
        track_case(case, |f| render_depth(kin, &case.gt[f], &cam).unwrap(), cfg).unwrap()
    }

    fn report(name: &str, r: &TrackResult) -> (f64, f64) {
        let m = r.joint_metrics.as_ref().unwrap();
        let deg = m.joint_rmse_rad.to_degrees();
        let mm = m.ee_rmse_m.unwrap() * 1e3;
        eprintln!(
            "{name}: joint RMSE {deg:.2}°, end effector {mm:.1} mm, {:.1} ms/frame, {} particles",
            r.ms_per_frame(),
            r.particles
        );
        (deg, mm)
    }

    #[test]
    fn same_seed_same_joints_on_one_and_two_threads() {
        let (scene, kin) = scene(chain(), 8, 3);
        let cfg = TrackConfig {
            evals: 300,
            seed: 9,
            ..TrackConfig::default()
        };
        let on = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| run(&scene, &kin, &cfg))
        };
        let (a, b) = (on(1), on(2));
        assert_eq!(a.joints, b.joints);
        // The seed matters (the comparison is not vacuous).
        let c = run(&scene, &kin, &TrackConfig { seed: 10, ..cfg });
        assert_ne!(a.joints, c.joints);
    }

    #[test]
    fn chain_is_tracked() {
        let (scene, kin) = scene(chain(), 45, 5);
        let r = run(&scene, &kin, &TrackConfig::default());
        let (deg, mm) = report("chain cpf", &r);
        assert!(deg < 3.0 && mm < 8.0, "{deg}° {mm} mm");
    }

    /// The arms' links are 20–60 cm long (one pixel at 2 m at the end of a
    /// 0.3 m link is ≈ 5°), the fingers' 5.5–7 cm (one pixel is ≈ 25°), so
    /// the fingers are barely resolved at 80×60: arm joints are held to
    /// 3° (the accuracy goal for the arms) with per-joint blocks (the
    /// paper's filter), the pooled RMSE with the fingers to 10°, and the
    /// palm centres to 15 mm (half a pixel), for per-joint and per-limb
    /// blocks. Per-limb blocks sample 7–8 joints at once (500 particles for
    /// 8 dimensions) and are expected to be less accurate on the arms, so
    /// they are held to "tracked" (palms, pooled), not to the 3° goal.
    #[test]
    fn two_arm_robot_is_tracked() {
        let (scene, kin) = scene(two_arm(), 30, 7);
        for blocks in [BlockKind::Coordinate, BlockKind::Limb] {
            let cfg = TrackConfig {
                blocks,
                ..TrackConfig::default()
            };
            let r = run(&scene, &kin, &cfg);
            let (deg, mm) = report(&format!("two_arm cpf {}", blocks.name()), &r);
            let m = r.joint_metrics.as_ref().unwrap();
            let arm: Vec<f64> = m
                .joints
                .iter()
                .filter(|j| j.name.contains("_j"))
                .map(|j| j.rmse.to_degrees())
                .collect();
            assert_eq!(arm.len(), 14);
            let arm_rmse = (arm.iter().map(|v| v * v).sum::<f64>() / 14.0).sqrt();
            eprintln!("  arm joints {arm_rmse:.2}°: {arm:.1?}");
            let arm_ok = blocks != BlockKind::Coordinate || arm_rmse < 3.0;
            assert!(
                arm_ok && deg < 10.0 && mm < 15.0,
                "{}: arms {arm_rmse}°, all {deg}°, {mm} mm",
                blocks.name()
            );
        }
    }

    /// The chain (`scene(chain(), frames, 5)`) with two free boxes of
    /// fixed shapes at `pose(f)` in frame `f`, and a function rendering
    /// frame `f` (ideal depth).
    fn chain_with_boxes(
        frames: usize,
        pose: impl Fn(usize) -> Vec<Isometry3<f64>>,
    ) -> (Case, impl Fn(usize) -> Vec<f32> + Send + Clone) {
        let (mut case, kin) = scene(chain(), frames, 5);
        let shapes = vec![
            Shape::Box {
                size: [0.10, 0.14, 0.08],
            },
            Shape::Box {
                size: [0.16, 0.09, 0.12],
            },
        ];
        let gt_poses: Vec<_> = (0..frames).map(pose).collect();
        case.scene.box_names = vec!["box0".into(), "box1".into()];
        case.scene.box_shapes = shapes.clone();
        case.scene.initial_poses = gt_poses[0].clone();
        case.gt_poses = Some(gt_poses.clone());
        let gt = case.gt.clone();
        let cam = case.scene.camera;
        let render = move |f: usize| {
            let boxes: Vec<_> = shapes.iter().copied().zip(gt_poses[f].clone()).collect();
            crate::synthetic::render_depth_with(&kin, &gt[f], &boxes, &cam).unwrap()
        };
        (case, render)
    }

    /// The chain with two free boxes: one sliding across in front of it at
    /// 0.95 m (hiding its links for part of the run), one turning beside it
    /// at 1.5 m. Ideal depth, the default filter. Bounds as for boxes on
    /// ideal depth (`crates/tracker/tests/tracking_accuracy.rs`: 8 mm / 4°) and as for the
    /// chain alone (3°, 8 mm at the tip): holding the tracks while the
    /// near box hides the links is what the shared occlusion model buys.
    #[test]
    fn boxes_and_a_chain_are_tracked_together() {
        use nalgebra::{Translation3, UnitQuaternion};
        let frames = 45;
        let (scene, render) = chain_with_boxes(frames, |f| {
            let t = f as f64 / 30.0;
            vec![
                Isometry3::from_parts(
                    Translation3::new(-0.3 + 0.3 * t, 0.03, 0.95),
                    UnitQuaternion::from_euler_angles(0.2, 0.3 * t, 0.1),
                ),
                Isometry3::from_parts(
                    Translation3::new(0.05, -0.22, 1.5),
                    UnitQuaternion::from_euler_angles(0.1 + 0.4 * t, -0.2, 0.3),
                ),
            ]
        });
        // The near box does hide the chain's links for part of the run: the
        // least visible fraction of a link, the box in the observation.
        let kin =
            Articulated::new(scene.scene.robots.clone(), JointProcessConfig::default()).unwrap();
        let gt = scene.gt.clone();
        let mut check = VisibilityCheck::new(&scene.scene.camera).unwrap();
        let least = (0..frames)
            .map(|f| {
                let links = kin.state_at(&gt[f]).unwrap();
                let posed: Vec<_> = kin
                    .shapes()
                    .into_iter()
                    .zip(links.box_poses().iter().copied())
                    .collect();
                let seen = check.fractions_observed(&posed, &render(f), 0.05).unwrap();
                seen.into_iter().fold(1.0, f64::min)
            })
            .fold(1.0, f64::min);
        assert!(least < 0.2, "a link is at least {least} visible");
        let r = track_case(&scene, render, &TrackConfig::default()).unwrap();
        let (deg, mm) = report("chain + 2 boxes cpf", &r);
        let b = r.metrics.as_ref().unwrap();
        let (bt, br) = (b.all.trans_rmse_m * 1e3, b.all.rot_rmse_rad.to_degrees());
        eprintln!("  boxes {bt:.2} mm, {br:.2}°; {} blocks", r.blocks);
        assert_eq!(r.blocks, 2 * 6 + 3);
        assert_eq!(r.poses[0].len(), 2);
        assert_eq!(r.shape_poses[0].len(), 2 + 4);
        assert!(deg < 3.0 && mm < 8.0, "chain: {deg}° {mm} mm");
        assert!(bt < 8.0 && br < 4.0, "boxes: {bt} mm {br}°");
        // Lost-box detection: both boxes confident and held throughout.
        assert_eq!(r.status.len(), frames);
        for st in r.status.iter().flatten() {
            assert!(st.confidence.is_some_and(|c| c > 0.5) && !st.lost, "{st:?}");
        }
    }

    /// A free box that jumps 25 cm sideways between two frames (faster than
    /// any process model follows) is declared lost by the detection,
    /// the links drawn as occluders; the other box is not.
    #[test]
    fn a_box_that_jumps_beside_a_robot_is_declared_lost() {
        use nalgebra::{Translation3, UnitQuaternion};
        let frames = 20;
        let (scene, render) = chain_with_boxes(frames, |f| {
            let jump = if f >= 8 { 0.25 } else { 0.0 };
            vec![
                Isometry3::from_parts(
                    Translation3::new(-0.25 + jump, 0.2, 1.0),
                    UnitQuaternion::from_euler_angles(0.2, 0.3, 0.1),
                ),
                Isometry3::from_parts(
                    Translation3::new(0.05, -0.22, 1.5),
                    UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
                ),
            ]
        });
        let r = track_case(&scene, render, &TrackConfig::default()).unwrap();
        let lost: Vec<[bool; 2]> = r.status.iter().map(|s| [s[0].lost, s[1].lost]).collect();
        assert!(lost[..8].iter().all(|l| l == &[false, false]), "{lost:?}");
        assert!(lost[frames - 1][0], "the jumped box is lost: {lost:?}");
        assert!(
            lost.iter().all(|l| !l[1]),
            "the other box is held: {lost:?}"
        );
    }

    /// Initial joints 0.6 rad (34°) off on every joint of the chain: the tip
    /// starts 15–20 cm away. Without annealed first-frame iterations the
    /// track is lost (measured: 25°, 180 mm from frame 10 on); with 10 it
    /// holds the chain's bounds (3°, 8 mm) from frame 10 on (measured 0.8°,
    /// 5 mm; 20 iterations: 0.3°, 0.8 mm).
    #[test]
    fn rough_initial_joints_converge_with_init_iterations() {
        let (mut scene, kin) = scene(chain(), 30, 5);
        for (q, d) in scene.scene.initial_q.iter_mut().zip([0.6, -0.6, 0.6]) {
            *q += d;
        }
        let cfg = |init_iterations| TrackConfig {
            init_iterations,
            metrics_from: 10,
            ..TrackConfig::default()
        };
        let (d0, m0) = report("chain, rough start", &run(&scene, &kin, &cfg(0)));
        let (d1, m1) = report(
            "chain, rough start, 10 iterations",
            &run(&scene, &kin, &cfg(10)),
        );
        assert!(d0 > 10.0 && m0 > 50.0, "the start is rough: {d0}° {m0} mm");
        assert!(d1 < 3.0 && m1 < 8.0, "{d1}° {m1} mm");
    }

    #[test]
    fn bad_settings_name_their_field() {
        let (mut scene, kin) = scene(chain(), 2, 1);
        let blank = |_f: usize| vec![0.0f32; 640 * 480];
        let split = TrackConfig {
            blocks: BlockKind::Split,
            ..TrackConfig::default()
        };
        let e = track_case(&scene, blank, &split).unwrap_err();
        assert!(e.to_string().starts_with("blocks:"), "{e}");
        let q = scene.scene.initial_q.pop();
        let e = track_case(&scene, blank, &TrackConfig::default()).unwrap_err();
        scene.scene.initial_q.extend(q);
        assert!(e.to_string().starts_with("initial joints:"), "{e}");
        let full = TrackConfig {
            scoring: ScoringKind::Full,
            evals: 30,
            ..TrackConfig::default()
        };
        let r = run(&scene, &kin, &full);
        assert_eq!(r.joints.len(), 2);
    }
}
