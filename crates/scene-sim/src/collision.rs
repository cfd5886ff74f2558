//! Interpenetration tests between boxes (parry3d cuboids).

use depth_render::Shape;
use nalgebra::{Isometry3, Vector3};
use parry3d::query::intersection_test;
use parry3d::shape::Cuboid;

/// The parry3d cuboid of `shape`, with every half extent grown by
/// `margin / 2` (so two grown boxes touch when the real ones are `margin`
/// apart).
fn cuboid(shape: &Shape, margin: f64) -> Cuboid {
    let h: Vector3<f64> = shape.half_extents().add_scalar(0.5 * margin);
    Cuboid::new(h.cast::<f32>())
}

/// Whether two boxes come closer than `margin` metres (0: whether they
/// interpenetrate or touch). Shapes are centred on their poses' origins.
pub fn boxes_intersect(
    a: &Shape,
    pose_a: &Isometry3<f64>,
    b: &Shape,
    pose_b: &Isometry3<f64>,
    margin: f64,
) -> bool {
    // parry3d works in f32; a pair it cannot decide counts as colliding.
    intersection_test(
        &pose_a.cast::<f32>(),
        &cuboid(a, margin),
        &pose_b.cast::<f32>(),
        &cuboid(b, margin),
    )
    .unwrap_or(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn separated_touching_and_rotated_boxes() {
        let a = Shape::Box {
            size: [0.1, 0.2, 0.3],
        };
        let p0 = Isometry3::translation(0.0, 0.0, 1.0);
        // 0.11 apart along x: the boxes' x half extents sum to 0.1.
        let p1 = Isometry3::translation(0.11, 0.0, 1.0);
        assert!(!boxes_intersect(&a, &p0, &a, &p1, 0.0));
        assert!(boxes_intersect(&a, &p0, &a, &p1, 0.02));
        let p2 = Isometry3::translation(0.09, 0.0, 1.0);
        assert!(boxes_intersect(&a, &p0, &a, &p2, 0.0));
        // Rotating the second box 90° about z puts its 0.2 edge along x.
        let p3 = Isometry3::from_parts(
            p1.translation,
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        assert!(boxes_intersect(&a, &p0, &a, &p3, 0.0));
    }
}
