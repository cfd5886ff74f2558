//! The pinhole camera model shared by every crate of the workspace.

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

use crate::error::RenderError;

/// A pinhole camera in the OpenCV frame (x right, y down, z forward).
///
/// Pixel `(col, row)` samples the ray through
/// `((col − cx)/fx, (row − cy)/fy, 1)`: pixel centres sit at integer
/// coordinates. Depth is camera z in metres (not range along the ray).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, in pixels.
    pub fx: f64,
    /// Focal length along y, in pixels.
    pub fy: f64,
    /// Principal point column.
    pub cx: f64,
    /// Principal point row.
    pub cy: f64,
}

impl Camera {
    /// The Kinect v1 IR camera the paper's authors used: 640×480, f = 580,
    /// c = (320, 240).
    pub const KINECT_V1: Camera = Camera {
        width: 640,
        height: 480,
        fx: 580.0,
        fy: 580.0,
        cx: 320.0,
        cy: 240.0,
    };

    /// Checks that the sizes and intrinsics are usable: positive, finite.
    /// The error names the offending field.
    pub fn validate(&self) -> Result<(), RenderError> {
        if self.width == 0 {
            return Err(RenderError::invalid("camera.width", "must be > 0"));
        }
        if self.height == 0 {
            return Err(RenderError::invalid("camera.height", "must be > 0"));
        }
        for (name, v) in [("camera.fx", self.fx), ("camera.fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(RenderError::invalid(
                    name,
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        for (name, v) in [("camera.cx", self.cx), ("camera.cy", self.cy)] {
            if !v.is_finite() {
                return Err(RenderError::invalid(
                    name,
                    format!("must be finite, got {v}"),
                ));
            }
        }
        Ok(())
    }

    /// Number of pixels, `width · height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Keeps every `k`-th pixel: pixel `(col, row)` of the result is pixel
    /// `(k·col, k·row)` of `self`; fx, fy, cx, cy are divided by `k` (exact
    /// under the integer-centre convention). Width and height round up so
    /// that every kept pixel lies inside the original image.
    ///
    /// # Panics
    /// If `k == 0`.
    pub fn downsample(&self, k: u32) -> Camera {
        assert!(k > 0, "downsample factor must be > 0");
        let kf = k as f64;
        Camera {
            width: self.width.div_ceil(k),
            height: self.height.div_ceil(k),
            fx: self.fx / kf,
            fy: self.fy / kf,
            cx: self.cx / kf,
            cy: self.cy / kf,
        }
    }

    /// The image of `self.downsample(k)` from `image` (row-major, this
    /// camera's size): pixel `(k·col, k·row)` of it, nothing averaged (a
    /// depth average across an edge is a surface nobody saw).
    ///
    /// # Panics
    /// If `k == 0` or `image` is not this camera's size.
    pub fn downsample_image<T: Copy>(&self, image: &[T], k: u32) -> Vec<T> {
        downsample_image(image, self.width as usize, self.height as usize, k as usize)
    }

    /// Projects a camera-frame point to pixel coordinates (col, row).
    /// Meaningful only for `p.z > 0`.
    pub fn project(&self, p: &Point3<f64>) -> Point2<f64> {
        Point2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy)
    }

    /// The camera-frame point at pixel `(col, row)` with camera z `depth`.
    pub fn unproject(&self, col: f64, row: f64, depth: f64) -> Point3<f64> {
        Point3::new(
            (col - self.cx) / self.fx * depth,
            (row - self.cy) / self.fy * depth,
            depth,
        )
    }
}

/// Keeps pixel `(k·col, k·row)` of a `width × height` row-major image; the
/// result is `ceil(width/k) × ceil(height/k)`, matching
/// [`Camera::downsample`].
///
/// # Panics
/// If `k == 0` or the image size does not match.
pub fn downsample_image<T: Copy>(image: &[T], width: usize, height: usize, k: usize) -> Vec<T> {
    assert!(k > 0, "downsample factor must be > 0");
    assert_eq!(image.len(), width * height, "image size");
    let (w, h) = (width.div_ceil(k), height.div_ceil(k));
    let mut out = Vec::with_capacity(w * h);
    for row in 0..h {
        let base = row * k * width;
        out.extend((0..w).map(|col| image[base + col * k]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsample_keeps_every_kth_pixel_exactly() {
        let cam = Camera::KINECT_V1;
        let small = cam.downsample(8);
        assert_eq!((small.width, small.height), (80, 60));
        // A point that lands on pixel (8·c, 8·r) lands on (c, r) downsampled.
        let p = cam.unproject(8.0 * 13.0, 8.0 * 21.0, 1.7);
        let q = small.project(&p);
        assert!((q.x - 13.0).abs() < 1e-9 && (q.y - 21.0).abs() < 1e-9);
    }

    #[test]
    fn validate_names_the_field() {
        let mut cam = Camera::KINECT_V1;
        cam.fy = -1.0;
        let e = cam.validate().unwrap_err().to_string();
        assert!(e.contains("camera.fy"), "{e}");
    }
}
