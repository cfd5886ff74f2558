//! Overlay images: the observed depth in grey with the estimated boxes'
//! projected edges drawn in colour, so a person can see the tracking.

use std::path::{Path, PathBuf};

use depth_render::geometry::{BOX_EDGES, box_corners_camera};
use depth_render::{Camera, RenderPose, Shape, Z_NEAR};
use image::{Rgb, RgbImage};
use nalgebra::Isometry3;

/// Distinct colours for the boxes (cycled).
const COLOURS: [[u8; 3]; 8] = [
    [230, 25, 75],
    [60, 180, 75],
    [255, 225, 25],
    [0, 130, 200],
    [245, 130, 48],
    [145, 30, 180],
    [70, 240, 240],
    [240, 50, 230],
];

/// Errors writing an overlay.
#[derive(Debug, thiserror::Error)]
pub enum OverlayError {
    /// The depth image does not match the camera.
    #[error("depth image has {got} pixels, the {width}×{height} camera needs {need}")]
    Size {
        /// Pixels given.
        got: usize,
        /// Camera width.
        width: u32,
        /// Camera height.
        height: u32,
        /// Pixels needed.
        need: usize,
    },
    /// The PNG could not be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O (or encoder) error.
        #[source]
        source: std::io::Error,
    },
}

/// Draws `depth` (metres; non-finite or ≤ 0 = no reading, shown black) in
/// grey, near = bright, with the edges of every box at its pose.
pub fn draw_overlay(
    depth: &[f32],
    camera: &Camera,
    shapes: &[Shape],
    poses: &[Isometry3<f64>],
) -> Result<RgbImage, OverlayError> {
    let (w, h) = (camera.width, camera.height);
    if depth.len() != camera.pixel_count() {
        return Err(OverlayError::Size {
            got: depth.len(),
            width: w,
            height: h,
            need: camera.pixel_count(),
        });
    }
    let valid = depth.iter().filter(|d| d.is_finite() && **d > 0.0);
    let (lo, hi) = valid.fold((f32::INFINITY, 0.0f32), |(a, b), &d| (a.min(d), b.max(d)));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut img = RgbImage::from_fn(w, h, |x, y| {
        let d = depth[(y * w + x) as usize];
        if d.is_finite() && d > 0.0 {
            let g = (255.0 - 200.0 * (d - lo) / span).clamp(0.0, 255.0) as u8;
            Rgb([g, g, g])
        } else {
            Rgb([0, 0, 0])
        }
    });
    for (i, (shape, pose)) in shapes.iter().zip(poses).enumerate() {
        let colour = Rgb(COLOURS[i % COLOURS.len()]);
        let corners = box_corners_camera(&shape.half_extents(), &pose.pose_matrix());
        for [a, b] in BOX_EDGES {
            let (p, q) = (corners[a], corners[b]);
            if p.z < Z_NEAR || q.z < Z_NEAR {
                continue;
            }
            let (p, q) = (camera.project(&p), camera.project(&q));
            draw_line(&mut img, (p.x, p.y), (q.x, q.y), colour);
        }
    }
    Ok(img)
}

/// A line from `a` to `b` (pixel coordinates, centres at integers), one
/// sample per pixel step, clipped to the image.
fn draw_line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), colour: Rgb<u8>) {
    let (w, h) = (img.width() as f64, img.height() as f64);
    let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil();
    if !steps.is_finite() || steps > 1e5 {
        return;
    }
    let n = steps.max(1.0) as usize;
    for s in 0..=n {
        let t = s as f64 / n as f64;
        let x = (a.0 + (b.0 - a.0) * t).round();
        let y = (a.1 + (b.1 - a.1) * t).round();
        if x >= 0.0 && y >= 0.0 && x < w && y < h {
            img.put_pixel(x as u32, y as u32, colour);
        }
    }
}

/// Writes `img` as PNG to `path` atomically ([`crate::plot::write_png`]).
pub fn write_png_atomic(img: &RgbImage, path: &Path) -> Result<(), OverlayError> {
    crate::plot::write_png(path, img).map_err(|source| OverlayError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_are_outlined_over_grey_depth() {
        let cam = Camera::KINECT_V1.downsample(4);
        let depth = vec![1.5f32; cam.pixel_count()];
        let shape = Shape::Box {
            size: [0.2, 0.2, 0.2],
        };
        let pose = Isometry3::translation(0.0, 0.0, 1.2);
        let img = draw_overlay(&depth, &cam, &[shape], &[pose]).unwrap();
        let red = Rgb(COLOURS[0]);
        let n = img.pixels().filter(|p| **p == red).count();
        // The front square's edges are ≈ 4 × 24 px long at f = 145, z = 1.1.
        assert!(n > 60, "{n}");
        assert!(draw_overlay(&depth[1..], &cam, &[shape], &[pose]).is_err());
    }
}
