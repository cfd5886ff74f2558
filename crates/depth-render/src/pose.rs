//! Poses as the renderer consumes them: any camera-from-object isometry
//! (f32 or f64) turned into a 3×4 matrix once per object and call.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

/// A rigid camera-from-object transform as a rotation matrix and a
/// translation, in f64: nalgebra's `IsometryMatrix3` laid out as the plain
/// `Matrix3` and `Vector3` the rasteriser's per-pixel loops and the GPU
/// upload read directly (a quaternion isometry is converted once per object
/// and call, not per pixel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseMatrix {
    /// Rotation (columns are the object's axes in the camera frame).
    pub rotation: Matrix3<f64>,
    /// Translation: the object's origin in the camera frame (metres).
    pub translation: Vector3<f64>,
}

impl PoseMatrix {
    /// Column `i` of the rotation: the object's axis `i` in the camera frame.
    #[inline]
    pub fn column(&self, i: usize) -> Vector3<f64> {
        self.rotation.column(i).into_owned()
    }

    /// The translation.
    #[inline]
    pub fn translation(&self) -> Vector3<f64> {
        self.translation
    }

    /// Transforms an object-frame point into the camera frame.
    #[inline]
    pub fn transform_point(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation * p.coords + self.translation)
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.rotation.iter().all(|v| v.is_finite())
            && self.translation.iter().all(|v| v.is_finite())
    }
}

/// Anything the renderer accepts as a camera-from-object pose.
///
/// Implemented for `Isometry3<f64>`, `Isometry3<f32>` and [`PoseMatrix`].
pub trait RenderPose: Sync {
    /// The pose as a rotation matrix and translation in f64.
    fn pose_matrix(&self) -> PoseMatrix;
}

impl RenderPose for Isometry3<f64> {
    #[inline]
    fn pose_matrix(&self) -> PoseMatrix {
        PoseMatrix {
            rotation: *self.rotation.to_rotation_matrix().matrix(),
            translation: self.translation.vector,
        }
    }
}

impl RenderPose for Isometry3<f32> {
    #[inline]
    fn pose_matrix(&self) -> PoseMatrix {
        PoseMatrix {
            rotation: self.rotation.to_rotation_matrix().matrix().cast::<f64>(),
            translation: self.translation.vector.cast::<f64>(),
        }
    }
}

impl RenderPose for PoseMatrix {
    #[inline]
    fn pose_matrix(&self) -> PoseMatrix {
        *self
    }
}
