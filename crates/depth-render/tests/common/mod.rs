//! Helpers shared by the renderer's integration tests.

use depth_render::{Camera, NO_SURFACE};

/// Counts pixels where `a` and `b` differ and panics on a difference that is
/// not on an edge of `a`. A pixel differs if coverage differs or depths
/// differ by more than `rel · max(z, 1 m)`. It is on an edge if `a`'s 3×3
/// neighbourhood mixes covered and uncovered pixels or spans at least half
/// the difference in depth. `what` names the case in the panic message.
pub fn differences_on_edges(cam: &Camera, a: &[f32], b: &[f32], rel: f32, what: &str) -> usize {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut n = 0;
    for y in 0..h {
        for x in 0..w {
            let (u, v) = (a[y * w + x], b[y * w + x]);
            let differs = if u == NO_SURFACE || v == NO_SURFACE {
                u != v
            } else {
                (u - v).abs() > rel * u.max(1.0)
            };
            if !differs {
                continue;
            }
            n += 1;
            let (mut lo, mut hi, mut covered, mut empty) = (f32::INFINITY, 0.0f32, false, false);
            for yy in y.saturating_sub(1)..(y + 2).min(h) {
                for xx in x.saturating_sub(1)..(x + 2).min(w) {
                    let q = a[yy * w + xx];
                    if q == NO_SURFACE {
                        empty = true;
                    } else {
                        covered = true;
                        lo = lo.min(q);
                        hi = hi.max(q);
                    }
                }
            }
            let jump = if u.is_finite() && v.is_finite() {
                (u - v).abs()
            } else {
                0.0
            };
            assert!(
                (covered && empty) || hi - lo >= 0.5 * jump,
                "{what}: pixel ({x},{y}) differs off an edge: {u} vs {v}"
            );
        }
    }
    n
}
