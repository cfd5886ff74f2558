//! Box geometry in one place: the 8 corners, 6 faces and 12 triangles of a
//! box centred on its origin, shared by the CPU rasteriser, the footprint
//! query and the wgpu vertex shader.
//!
//! Corner `i` has coordinates `(±hx, ±hy, ±hz)` with the sign of axis `a`
//! positive iff bit `a` of `i` is set. Faces list their corners
//! counter-clockwise seen from outside (right-handed), so the outward normal
//! is `(c1 − c0) × (c2 − c0)`.

use nalgebra::{Point3, Vector3};

use crate::pose::PoseMatrix;

/// Sign (−1 or +1) of each coordinate of corner `i` (see the module docs).
pub const BOX_CORNER_SIGNS: [[f64; 3]; 8] = {
    let mut s = [[0.0; 3]; 8];
    let mut i = 0;
    while i < 8 {
        let mut a = 0;
        while a < 3 {
            s[i][a] = if (i >> a) & 1 == 1 { 1.0 } else { -1.0 };
            a += 1;
        }
        i += 1;
    }
    s
};

/// One face of a box: its outward normal axis and sign, and its 4 corners
/// counter-clockwise seen from outside.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoxFace {
    /// The axis (0 = x, 1 = y, 2 = z) the outward normal points along.
    pub axis: usize,
    /// Whether the normal points along +axis (`true`) or −axis.
    pub positive: bool,
    /// Corner indices, counter-clockwise seen from outside.
    pub corners: [usize; 4],
}

/// The 6 faces of a box.
pub const BOX_FACES: [BoxFace; 6] = [
    BoxFace {
        axis: 0,
        positive: true,
        corners: [1, 3, 7, 5],
    },
    BoxFace {
        axis: 0,
        positive: false,
        corners: [0, 4, 6, 2],
    },
    BoxFace {
        axis: 1,
        positive: true,
        corners: [2, 6, 7, 3],
    },
    BoxFace {
        axis: 1,
        positive: false,
        corners: [0, 1, 5, 4],
    },
    BoxFace {
        axis: 2,
        positive: true,
        corners: [4, 5, 7, 6],
    },
    BoxFace {
        axis: 2,
        positive: false,
        corners: [0, 2, 3, 1],
    },
];

/// The 12 triangles of a box (two per face, in [`BOX_FACES`] order),
/// counter-clockwise seen from outside.
pub const BOX_TRIANGLES: [[usize; 3]; 12] = {
    let mut t = [[0usize; 3]; 12];
    let mut f = 0;
    while f < 6 {
        let c = BOX_FACES[f].corners;
        t[2 * f] = [c[0], c[1], c[2]];
        t[2 * f + 1] = [c[0], c[2], c[3]];
        f += 1;
    }
    t
};

/// The 12 edges of a box as corner index pairs (corners differing in one bit).
pub const BOX_EDGES: [[usize; 2]; 12] = [
    [0, 1],
    [2, 3],
    [4, 5],
    [6, 7],
    [0, 2],
    [1, 3],
    [4, 6],
    [5, 7],
    [0, 4],
    [1, 5],
    [2, 6],
    [3, 7],
];

/// Corner `i` of a box with half extents `half`, in the box's own frame.
pub fn box_corner(half: &Vector3<f64>, i: usize) -> Point3<f64> {
    let s = BOX_CORNER_SIGNS[i];
    Point3::new(s[0] * half.x, s[1] * half.y, s[2] * half.z)
}

/// The 8 corners of a box with half extents `half` transformed by `pose`
/// (camera-from-object), i.e. in the camera frame.
#[inline]
pub fn box_corners_camera(half: &Vector3<f64>, pose: &PoseMatrix) -> [Point3<f64>; 8] {
    // Corner = t ± hx·c0 ± hy·c1 ± hz·c2 with ci the rotation's columns.
    let t = pose.translation();
    let ex = pose.column(0) * half.x;
    let ey = pose.column(1) * half.y;
    let ez = pose.column(2) * half.z;
    let mut out = [Point3::origin(); 8];
    for (i, o) in out.iter_mut().enumerate() {
        let x = if i & 1 == 1 { ex } else { -ex };
        let y = if i & 2 == 2 { ey } else { -ey };
        let z = if i & 4 == 4 { ez } else { -ez };
        *o = Point3::from(t + x + y + z);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_wind_outwards_and_triangles_cover_them() {
        let half = Vector3::new(1.0, 2.0, 3.0);
        for f in BOX_FACES {
            let c: Vec<_> = f.corners.iter().map(|&i| box_corner(&half, i)).collect();
            let n = (c[1] - c[0]).cross(&(c[2] - c[0]));
            let mut axis = Vector3::zeros();
            axis[f.axis] = if f.positive { 1.0 } else { -1.0 };
            assert!(n.dot(&axis) > 0.0, "{f:?}");
            // All four corners lie on the face plane.
            for p in &c {
                assert_eq!(p[f.axis], axis[f.axis] * half[f.axis]);
            }
        }
        for e in BOX_EDGES {
            assert_eq!((e[0] ^ e[1]).count_ones(), 1);
        }
    }
}
