//! Robots in a sequence: a name, a robot description (the `robot` crate's
//! RON or URDF) loaded into a [`KinematicTree`], an optional root pose and
//! the joint values at the first frame; and the checks of joint vectors.

use std::collections::HashMap;
use std::path::{Component, Path};
use std::sync::Arc;

use nalgebra::Isometry3;
use robot::{KinematicTree, RobotDescription, RobotError};

use crate::error::SequenceError;

/// A robot of a sequence, its description loaded and validated.
///
/// The [`tree`](Self::tree) has the sequence's root pose applied (the
/// description's `root_pose` unless the sequence overrides it), so its
/// forward kinematics give camera-from-link poses directly. Cheap to clone
/// (the description and the tree are shared).
#[derive(Debug, Clone)]
pub struct SequenceRobot {
    name: String,
    description_file: String,
    description_text: Arc<str>,
    description: Arc<RobotDescription>,
    tree: Arc<KinematicTree>,
    root_pose: Option<Isometry3<f64>>,
    initial_joints: Vec<f64>,
}

/// Whether `file` names a URDF description (extension `urdf`, any case).
fn is_urdf(file: &str) -> bool {
    Path::new(file)
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("urdf"))
}

impl SequenceRobot {
    /// A robot from its description's text. `description_file` is the path
    /// the sequence gives it (relative to the sequence directory; it picks
    /// URDF for a `.urdf` extension, RON otherwise) and `origin` names the
    /// text in the robot crate's errors (the full path, say). `root_pose`
    /// (camera-from-root) overrides the description's; `initial_joints` is
    /// checked when the sequence is validated.
    pub fn from_text(
        name: impl Into<String>,
        description_file: impl Into<String>,
        text: impl Into<Arc<str>>,
        origin: &str,
        root_pose: Option<Isometry3<f64>>,
        initial_joints: Vec<f64>,
    ) -> Result<Self, RobotError> {
        let description_file = description_file.into();
        let text: Arc<str> = text.into();
        let description = if is_urdf(&description_file) {
            RobotDescription::from_urdf_str(&text, origin)?
        } else {
            RobotDescription::from_ron_str(&text, origin)?
        };
        let mut tree = KinematicTree::new(&description)?;
        if let Some(p) = root_pose {
            tree.set_root_pose(p);
        }
        Ok(SequenceRobot {
            name: name.into(),
            description_file,
            description_text: text,
            description: Arc::new(description),
            tree: Arc::new(tree),
            root_pose,
            initial_joints,
        })
    }

    /// A robot whose description is the file `path` (read now); the
    /// sequence will name it by its file name (and [`SequenceWriter`](crate::SequenceWriter)
    /// copies it there).
    pub fn from_file(
        name: impl Into<String>,
        path: &Path,
        root_pose: Option<Isometry3<f64>>,
        initial_joints: Vec<f64>,
    ) -> Result<Self, RobotError> {
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let file = path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_else(|| "robot.ron".into());
        Self::from_text(
            name,
            file,
            text,
            &path.display().to_string(),
            root_pose,
            initial_joints,
        )
    }

    /// The same robot with another root pose override (`None`: the
    /// description's `root_pose`).
    pub fn with_root_pose(mut self, root_pose: Option<Isometry3<f64>>) -> Self {
        let mut tree = (*self.tree).clone();
        tree.set_root_pose(root_pose.unwrap_or_else(|| self.description.root_pose.to_isometry()));
        self.tree = Arc::new(tree);
        self.root_pose = root_pose;
        self
    }

    /// The same robot with another initial joint vector.
    pub fn with_initial_joints(mut self, initial_joints: Vec<f64>) -> Self {
        self.initial_joints = initial_joints;
        self
    }

    /// The robot's name in the sequence.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The description's path as the sequence gives it (relative to the
    /// sequence directory).
    pub fn description_file(&self) -> &str {
        &self.description_file
    }

    /// The description's text, as read (written back verbatim on save).
    pub fn description_text(&self) -> &str {
        &self.description_text
    }

    /// The parsed description (its `root_pose` is the file's, not the
    /// sequence's override: use [`tree`](Self::tree) for kinematics).
    pub fn description(&self) -> &RobotDescription {
        &self.description
    }

    /// The kinematic tree, with the sequence's root pose applied.
    pub fn tree(&self) -> &KinematicTree {
        &self.tree
    }

    /// Camera-from-root: the sequence's override, else the description's.
    pub fn root_pose(&self) -> &Isometry3<f64> {
        self.tree.root_pose()
    }

    /// The root pose override the sequence file gives, if any.
    pub fn root_pose_override(&self) -> Option<&Isometry3<f64>> {
        self.root_pose.as_ref()
    }

    /// Joint values at the first frame (one per coordinate of
    /// [`tree`](Self::tree), within its limits once validated).
    pub fn initial_joints(&self) -> &[f64] {
        &self.initial_joints
    }

    /// Number of joint coordinates.
    pub fn dof(&self) -> usize {
        self.tree.dof()
    }
}

/// Checks one joint vector of `robot` (`field` names it): one finite value
/// per coordinate, and, with `limits`, each within its joint limits.
pub(crate) fn check_joints(
    robot: &SequenceRobot,
    q: &[f64],
    field: &str,
    limits: bool,
    path: &str,
) -> Result<(), SequenceError> {
    let tree = robot.tree();
    if q.len() != tree.dof() {
        return Err(SequenceError::invalid(
            path,
            field,
            format!(
                "has {} values but robot \"{}\" ({}) has {} joint coordinates",
                q.len(),
                robot.name(),
                robot.description_file(),
                tree.dof()
            ),
        ));
    }
    let names = tree.coordinate_names();
    for (c, &v) in q.iter().enumerate() {
        if !v.is_finite() {
            return Err(SequenceError::invalid(
                path,
                format!("{field}[{c}]"),
                format!("joint \"{}\" must be finite, got {v}", names[c]),
            ));
        }
        let (lo, hi) = (tree.lower_limits()[c], tree.upper_limits()[c]);
        if limits && !(lo..=hi).contains(&v) {
            return Err(SequenceError::invalid(
                path,
                format!("{field}[{c}]"),
                format!(
                    "joint \"{}\" value {v} is outside its limits [{lo}, {hi}]",
                    names[c]
                ),
            ));
        }
    }
    Ok(())
}

/// Checks that description files can be written inside a sequence
/// directory: relative, no `..`, and one text per file.
pub(crate) fn check_description_files(
    robots: &[SequenceRobot],
    path: &str,
) -> Result<(), SequenceError> {
    let mut texts: HashMap<&str, &str> = HashMap::new();
    for (i, r) in robots.iter().enumerate() {
        let file = r.description_file();
        let inside = !file.trim().is_empty()
            && Path::new(file)
                .components()
                .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
        if !inside {
            return Err(SequenceError::invalid(
                path,
                format!("robots[{i}].description"),
                format!("\"{file}\" must be a relative path inside the sequence directory"),
            ));
        }
        let first = Path::new(file)
            .components()
            .find(|c| matches!(c, Component::Normal(_)));
        let own = first.is_some_and(|c| c.as_os_str() == "depth")
            || Path::new(file) == Path::new(crate::SEQUENCE_FILE);
        if own {
            return Err(SequenceError::invalid(
                path,
                format!("robots[{i}].description"),
                format!("\"{file}\" would overwrite the sequence's own files"),
            ));
        }
        match texts.insert(file, r.description_text()) {
            Some(t) if t != r.description_text() => {
                return Err(SequenceError::invalid(
                    path,
                    format!("robots[{i}].description"),
                    format!("\"{file}\" is used by an earlier robot with a different description"),
                ));
            }
            _ => {}
        }
    }
    Ok(())
}
