//! The downsampled frame: depth, explained mask and learnt background on
//! every `k`-th pixel, with invalid readings mapped to `NO_SURFACE`.

use depth_render::{Camera, NO_SURFACE};

use crate::{DetectError, Frame};

/// One frame on the downsampled grid.
pub(crate) struct Grid {
    /// The integer downsampling factor.
    pub k: u32,
    /// The downsampled camera (`Camera::downsample(k)`).
    pub camera: Camera,
    /// Width and height of the grid.
    pub w: usize,
    pub h: usize,
    /// Depth in metres; `NO_SURFACE` where there is no usable reading.
    pub depth: Vec<f32>,
    /// Pixels explained by other objects.
    pub explained: Vec<bool>,
    /// Learnt background depth, if given (`NO_SURFACE` where unknown).
    pub background: Option<Vec<f32>>,
}

/// Checks the slices of `frame` against its camera.
pub(crate) fn check_frame(frame: &Frame<'_>) -> Result<(), DetectError> {
    frame.camera.validate().map_err(DetectError::Camera)?;
    let need = frame.camera.pixel_count();
    let check = |field: &'static str, got: usize| {
        if got == need {
            Ok(())
        } else {
            Err(DetectError::SliceLength {
                field,
                got,
                width: frame.camera.width,
                height: frame.camera.height,
                need,
            })
        }
    };
    check("depth", frame.depth.len())?;
    if let Some(e) = frame.explained {
        check("explained", e.len())?;
    }
    if let Some(b) = frame.background {
        check("background", b.len())?;
    }
    Ok(())
}

/// The smallest integer factor `k` for which the `k`-downsampled camera
/// has at most `max_pixels` pixels.
pub(crate) fn factor(camera: &Camera, max_pixels: usize) -> u32 {
    let mut k = 1u32;
    while (camera.width.div_ceil(k) as usize) * (camera.height.div_ceil(k) as usize) > max_pixels {
        k += 1;
    }
    k
}

/// A usable reading: finite and positive.
pub(crate) fn usable(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

impl Grid {
    /// Downsamples a checked frame to at most `max_pixels` pixels.
    pub fn new(frame: &Frame<'_>, max_pixels: usize) -> Grid {
        let k = factor(frame.camera, max_pixels);
        let camera = frame.camera.downsample(k);
        let (w, h) = (camera.width as usize, camera.height as usize);
        let fw = frame.camera.width as usize;
        let ku = k as usize;
        let mut depth = Vec::with_capacity(w * h);
        let mut explained = Vec::with_capacity(w * h);
        let mut background = frame.background.map(|_| Vec::with_capacity(w * h));
        for row in 0..h {
            for col in 0..w {
                let i = row * ku * fw + col * ku;
                let d = frame.depth[i];
                depth.push(if usable(d) { d } else { NO_SURFACE });
                explained.push(frame.explained.is_some_and(|e| e[i]));
                if let (Some(b), Some(out)) = (frame.background, background.as_mut()) {
                    let v = b[i];
                    out.push(if usable(v) { v } else { NO_SURFACE });
                }
            }
        }
        Grid {
            k,
            camera,
            w,
            h,
            depth,
            explained,
            background,
        }
    }

    /// Side of one grid pixel at depth `z`, in metres.
    pub fn pixel_size(&self, z: f64) -> f64 {
        z / self.camera.fx.min(self.camera.fy)
    }
}
