//! Shapes, poses and scene files (RON).
//!
//! A scene file has exactly this shape:
//!
//! ```ron
//! (
//!     camera: (width: 640, height: 480, fx: 580.0, fy: 580.0, cx: 320.0, cy: 240.0),
//!     objects: [
//!         (shape: Box(size: (0.10, 0.15, 0.20)),
//!          pose: (translation: (0.05, -0.02, 1.20), rotation: (0.0, 0.3826834, 0.0, 0.9238795))),
//!     ],
//! )
//! ```
//!
//! Poses are camera-from-object; `rotation` is a quaternion (x, y, z, w).
//! **Quaternions**: a norm within [`QUATERNION_NORM_TOLERANCE`] of 1 is
//! normalised (files carry rounded decimals); anything further from unit
//! length, or non-finite, is rejected with an error naming the field.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::error::RenderError;

/// How far from 1 a quaternion's norm may be before it is rejected.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// A rigid shape in its own frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// A box centred on the origin with full edge lengths `size` (metres)
    /// along the object's x, y and z axes.
    Box {
        /// Full edge lengths (sx, sy, sz) in metres.
        size: [f64; 3],
    },
}

/// The six permutations of three axes, in lexicographic order.
pub const AXIS_PERMUTATIONS: [[usize; 3]; 6] = [
    [0, 1, 2],
    [0, 2, 1],
    [1, 0, 2],
    [1, 2, 0],
    [2, 0, 1],
    [2, 1, 0],
];

/// The proper rotations (box frame) that map a box of full edge lengths
/// `size` onto itself, the identity first: the signed permutation matrices
/// of determinant +1 that send every axis to one of equal length
/// (`equal(a, b)` says whether edges `a` and `b` count as equal) — 4 for
/// distinct edges, 8 with two equal edges, 24 for a cube. The order is
/// fixed: axis permutations in lexicographic order, then sign patterns.
pub fn box_symmetries(size: [f64; 3], equal: impl Fn(f64, f64) -> bool) -> Vec<Matrix3<f64>> {
    let mut out = vec![Matrix3::identity()];
    for perm in AXIS_PERMUTATIONS {
        // Row i has its non-zero entry in column perm[i]: the box's axis
        // perm[i] is sent to axis i, so their edges must be equal.
        if !(0..3).all(|i| equal(size[i], size[perm[i]])) {
            continue;
        }
        for signs in 0..8u32 {
            let mut m = Matrix3::zeros();
            for i in 0..3 {
                m[(i, perm[i])] = if signs & (1 << i) != 0 { -1.0 } else { 1.0 };
            }
            if m.determinant() < 0.0 || m == Matrix3::identity() {
                continue;
            }
            out.push(m);
        }
    }
    out
}

impl Shape {
    /// Checks sizes are finite and positive; `field` prefixes the error.
    pub fn validate(&self, field: &str) -> Result<(), RenderError> {
        match self {
            Shape::Box { size } => {
                if size.iter().all(|s| s.is_finite() && *s > 0.0) {
                    Ok(())
                } else {
                    Err(RenderError::invalid(
                        format!("{field}.size"),
                        format!("box edges must be finite and > 0, got {size:?}"),
                    ))
                }
            }
        }
    }

    /// Half extents of the box, as a vector.
    pub fn half_extents(&self) -> Vector3<f64> {
        match self {
            Shape::Box { size } => Vector3::new(size[0], size[1], size[2]) * 0.5,
        }
    }
}

/// A pose as written in scene and sequence files, with its rotation as a
/// unit quaternion: `(translation: (x, y, z), rotation: (x, y, z, w))`.
/// (Robot files write poses as translation and roll-pitch-yaw instead:
/// `robot::RpyPoseDef`.)
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QuaternionPoseDef {
    /// Translation in metres.
    pub translation: [f64; 3],
    /// Unit quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

impl QuaternionPoseDef {
    /// Converts to an isometry, validating finiteness and the quaternion norm
    /// (see the module docs); `field` names the pose in errors.
    pub fn to_isometry(&self, field: &str) -> Result<Isometry3<f64>, RenderError> {
        if !self.translation.iter().all(|v| v.is_finite()) {
            return Err(RenderError::invalid(
                format!("{field}.translation"),
                format!("must be finite, got {:?}", self.translation),
            ));
        }
        let [x, y, z, w] = self.rotation;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !n.is_finite() || (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(RenderError::invalid(
                format!("{field}.rotation"),
                format!(
                    "must be a unit quaternion (x, y, z, w), got {:?} with norm {n}",
                    self.rotation
                ),
            ));
        }
        let t = self.translation;
        Ok(Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_quaternion(q),
        ))
    }

    /// The file form of an isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        QuaternionPoseDef {
            translation: [t.x, t.y, t.z],
            rotation: [q.i, q.j, q.k, q.w],
        }
    }
}

/// One object of a scene file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SceneObjectDef {
    /// Its shape.
    pub shape: Shape,
    /// Camera-from-object pose.
    pub pose: QuaternionPoseDef,
}

/// A scene file as written on disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneDef {
    /// The camera.
    pub camera: Camera,
    /// The objects.
    pub objects: Vec<SceneObjectDef>,
}

/// A validated scene: camera, shapes and camera-from-object poses.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The camera.
    pub camera: Camera,
    /// One shape per object.
    pub shapes: Vec<Shape>,
    /// One camera-from-object pose per object, in `shapes` order.
    pub poses: Vec<Isometry3<f64>>,
}

impl Scene {
    /// Parses and validates a scene from RON text; `origin` names the
    /// source (a file name) in errors.
    pub fn from_ron_str(text: &str, origin: &str) -> Result<Scene, RenderError> {
        let def: SceneDef = ron::from_str(text).map_err(|source| RenderError::Parse {
            path: origin.to_string(),
            source: Box::new(source),
        })?;
        Scene::from_def(&def).map_err(|e| RenderError::InFile {
            path: origin.to_string(),
            source: Box::new(e),
        })
    }

    /// Reads, parses and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, RenderError> {
        let text = std::fs::read_to_string(path).map_err(|source| RenderError::Io {
            path: path.to_path_buf(),
            action: "cannot read",
            source,
        })?;
        Scene::from_ron_str(&text, &path.display().to_string())
    }

    /// Validates a parsed scene definition.
    pub fn from_def(def: &SceneDef) -> Result<Scene, RenderError> {
        def.camera.validate()?;
        let mut shapes = Vec::with_capacity(def.objects.len());
        let mut poses = Vec::with_capacity(def.objects.len());
        for (i, o) in def.objects.iter().enumerate() {
            o.shape.validate(&format!("objects[{i}].shape"))?;
            shapes.push(o.shape);
            poses.push(o.pose.to_isometry(&format!("objects[{i}].pose"))?);
        }
        Ok(Scene {
            camera: def.camera,
            shapes,
            poses,
        })
    }

    /// The file form of this scene.
    pub fn to_def(&self) -> SceneDef {
        SceneDef {
            camera: self.camera,
            objects: self
                .shapes
                .iter()
                .zip(&self.poses)
                .map(|(s, p)| SceneObjectDef {
                    shape: *s,
                    pose: QuaternionPoseDef::from_isometry(p),
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_symmetries_are_the_rotations_keeping_the_edges() {
        let exact = |a: f64, b: f64| a == b;
        for (size, n) in [
            ([0.1, 0.2, 0.3], 4),
            ([0.2, 0.2, 0.3], 8),
            ([0.2, 0.3, 0.2], 8),
            ([0.2, 0.2, 0.2], 24),
        ] {
            let all = box_symmetries(size, exact);
            assert_eq!(all.len(), n, "{size:?}");
            assert_eq!(all[0], Matrix3::identity());
            for (i, m) in all.iter().enumerate() {
                assert!((m.determinant() - 1.0).abs() < 1e-12);
                // The edge along each axis equals the edge it came from.
                let e = Vector3::from(size);
                let moved = m.abs() * e;
                assert_eq!(moved, e, "{size:?} {m}");
                assert!(all[..i].iter().all(|o| o != m), "duplicate");
            }
        }
    }

    const EXAMPLE: &str = r#"(
    camera: (width: 640, height: 480, fx: 580.0, fy: 580.0, cx: 320.0, cy: 240.0),
    objects: [
        (shape: Box(size: (0.10, 0.15, 0.20)),
         pose: (translation: (0.05, -0.02, 1.20), rotation: (0.0, 0.3826834, 0.0, 0.9238795))),
    ],
)"#;

    #[test]
    fn parses_the_documented_example() {
        let s = Scene::from_ron_str(EXAMPLE, "example").unwrap();
        assert_eq!(s.shapes.len(), 1);
        assert!((s.poses[0].rotation.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-6);
    }

    #[test]
    fn rejects_non_unit_quaternion_and_bad_size() {
        let bad = EXAMPLE.replace("0.9238795", "1.9238795");
        let e = Scene::from_ron_str(&bad, "f.ron").unwrap_err().to_string();
        assert!(e.contains("objects[0].pose.rotation"), "{e}");
        let bad = EXAMPLE.replace("0.10, 0.15", "-0.10, 0.15");
        let e = Scene::from_ron_str(&bad, "f.ron").unwrap_err().to_string();
        assert!(e.contains("objects[0].shape.size"), "{e}");
        let e = Scene::from_ron_str("(camera: ", "f.ron")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f.ron:"), "{e}");
    }

    #[test]
    fn round_trips() {
        let s = Scene::from_ron_str(EXAMPLE, "example").unwrap();
        let text = ron::ser::to_string_pretty(&s.to_def(), Default::default()).unwrap();
        let t = Scene::from_ron_str(&text, "again").unwrap();
        assert_eq!(s.shapes, t.shapes);
        assert!((s.poses[0].translation.vector - t.poses[0].translation.vector).norm() < 1e-12);
    }
}
