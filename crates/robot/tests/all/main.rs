//! Integration tests of the `robot` crate. They read only the repository's
//! `assets/robots/` (through `CARGO_MANIFEST_DIR`).

mod assets;
mod kinematics;
mod mimic;
mod urdf_io;
mod validation;

use std::path::PathBuf;

use nalgebra::Isometry3;
use robot::{KinematicTree, RobotDescription};

/// `assets/robots/NAME` of the repository.
pub fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/robots")
        .join(name)
}

/// The two-arm asset.
pub fn two_arm() -> (RobotDescription, KinematicTree) {
    let desc = RobotDescription::load(&asset("two_arm.ron")).expect("two_arm.ron loads");
    let tree = KinematicTree::new(&desc).expect("two_arm.ron builds");
    (desc, tree)
}

/// A small deterministic generator (SplitMix64), to avoid a dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi].
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// A joint vector within the limits (unbounded coordinates in [−π, π]).
    pub fn q(&mut self, tree: &KinematicTree) -> Vec<f64> {
        tree.lower_limits()
            .iter()
            .zip(tree.upper_limits())
            .map(|(&lo, &hi)| {
                let lo = if lo.is_finite() {
                    lo
                } else {
                    -std::f64::consts::PI
                };
                let hi = if hi.is_finite() {
                    hi
                } else {
                    std::f64::consts::PI
                };
                self.range(lo, hi)
            })
            .collect()
    }
}

/// Largest difference between two isometries (translation in metres plus
/// rotation-matrix entries).
pub fn pose_diff(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    let dt = (a.translation.vector - b.translation.vector).amax();
    let dr = (a.rotation.to_rotation_matrix().matrix() - b.rotation.to_rotation_matrix().matrix())
        .amax();
    dt.max(dr)
}

/// Asserts two pose lists agree to `tol`.
pub fn assert_poses_eq(a: &[Isometry3<f64>], b: &[Isometry3<f64>], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let d = pose_diff(x, y);
        assert!(d <= tol, "{what}: pose {i} differs by {d}:\n{x}\n{y}");
    }
}
