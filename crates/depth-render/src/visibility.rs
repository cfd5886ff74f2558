//! How much of each box the camera sees: the simulator's visibility
//! constraint (`scene-sim`) and the tracker's visible-only error metrics.
//!
//! The *visible fraction* of a box is the number of image pixels it covers
//! in the full scene (in front of every other box and the statics) divided
//! by the number of pixels its silhouette covers when rendered alone on an
//! unbounded image plane. The denominator counts the part of the silhouette
//! that falls outside the image too, so a box that has mostly left the
//! image counts as mostly hidden, exactly like a box mostly behind another.
//!
//! Both counts are made on one canvas: the camera's image padded by one
//! image width left and right and one image height above and below (nine
//! times the pixels, of which only the boxes' footprints are ever touched
//! when rendering alone). A silhouette that reaches further out than that is
//! clipped there; inside the simulator's working volume (box centres in the
//! inner 84 % of the image, at least 0.8 m away, boxes at most 25 cm) no
//! silhouette reaches half that far.
//!
//! [`VisibilityCheck::reduced`] runs at the camera downsampled by
//! [`VISIBILITY_DOWNSAMPLE`] (160×120 for a 640×480 camera), which is what
//! the simulator uses: it costs one scene render plus one silhouette render
//! per box for each tested configuration.

use nalgebra::Isometry3;

use crate::{Camera, NO_SURFACE, PixelRect, Rasterizer, RenderError, Shape};

/// A shape and its camera-from-shape pose.
pub type Posed = (Shape, Isometry3<f64>);

/// Downsampling of the camera used by [`VisibilityCheck::reduced`] (when the
/// image stays at least [`VISIBILITY_MIN_WIDTH`] wide).
pub const VISIBILITY_DOWNSAMPLE: u32 = 4;
/// Narrowest image [`VisibilityCheck::reduced`] downsamples to; narrower
/// cameras are checked at the largest factor of 4, 2, 1 that keeps it.
pub const VISIBILITY_MIN_WIDTH: u32 = 160;

/// Work done by a [`VisibilityCheck`] so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VisibilityStats {
    /// Configurations tested (each costs one full-scene render).
    pub scene_renders: u64,
    /// Single-box silhouette renders.
    pub silhouette_renders: u64,
}

/// Computes visible fractions for one camera, reusing its buffers.
#[derive(Debug, Clone)]
pub struct VisibilityCheck {
    camera: Camera,
    raster: Rasterizer,
    /// The image inside the padded canvas.
    image: PixelRect,
    pad: (u32, u32),
    canvas_width: usize,
    scene: Vec<f32>,
    alone: Vec<f32>,
    stats: VisibilityStats,
}

impl VisibilityCheck {
    /// A check at the resolution of `camera` itself.
    pub fn new(camera: &Camera) -> Result<Self, RenderError> {
        camera.validate()?;
        let pad = (camera.width, camera.height);
        let canvas = Camera {
            width: camera.width + 2 * pad.0,
            height: camera.height + 2 * pad.1,
            cx: camera.cx + pad.0 as f64,
            cy: camera.cy + pad.1 as f64,
            ..*camera
        };
        let raster = Rasterizer::new(&canvas)?;
        let image = PixelRect {
            x0: pad.0,
            y0: pad.1,
            x1: pad.0 + camera.width - 1,
            y1: pad.1 + camera.height - 1,
        };
        Ok(VisibilityCheck {
            camera: *camera,
            raster,
            image,
            pad,
            canvas_width: canvas.width as usize,
            scene: vec![NO_SURFACE; canvas.pixel_count()],
            alone: vec![NO_SURFACE; canvas.pixel_count()],
            stats: VisibilityStats::default(),
        })
    }

    /// The check the simulator uses: `camera` downsampled by
    /// [`VISIBILITY_DOWNSAMPLE`] (or by 2, or not at all, whichever is the
    /// largest that keeps the image at least [`VISIBILITY_MIN_WIDTH`] wide).
    pub fn reduced(camera: &Camera) -> Result<Self, RenderError> {
        let k = [VISIBILITY_DOWNSAMPLE, 2, 1]
            .into_iter()
            .find(|&k| k == 1 || camera.width / k >= VISIBILITY_MIN_WIDTH)
            .unwrap_or(1);
        Self::new(&if k > 1 { camera.downsample(k) } else { *camera })
    }

    /// The camera the fractions are measured with.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The work done so far.
    pub fn stats(&self) -> VisibilityStats {
        self.stats
    }

    /// Renders the scene (every box and static) into the image part of the
    /// canvas.
    fn render_scene(&mut self, boxes: &[Posed], statics: &[Posed]) {
        self.stats.scene_renders += 1;
        self.raster.clear(self.image, &mut self.scene);
        for (s, p) in boxes {
            self.raster.draw_box(s, p, self.image, &mut self.scene);
        }
        for (s, p) in statics {
            self.raster.draw_box(s, p, self.image, &mut self.scene);
        }
    }

    /// The visible fraction of `shape` at `pose` in the scene last rendered.
    fn fraction(&mut self, shape: &Shape, pose: &Isometry3<f64>) -> f64 {
        self.fraction_with(shape, pose, None)
    }

    /// [`VisibilityCheck::fraction`]; with `observed = Some((depth, tol))`
    /// an image pixel also counts as hidden where the observed depth (this
    /// check's camera, row-major) is finite, positive and more than `tol`
    /// nearer than the box.
    fn fraction_with(
        &mut self,
        shape: &Shape,
        pose: &Isometry3<f64>,
        observed: Option<(&[f32], f32)>,
    ) -> f64 {
        self.stats.silhouette_renders += 1;
        let Some(rect) = self.raster.footprint(shape, pose) else {
            // Nowhere on the canvas (or behind the camera): not visible.
            return 0.0;
        };
        self.raster.clear(rect, &mut self.alone);
        self.raster.draw_box(shape, pose, rect, &mut self.alone);
        let w = self.canvas_width;
        let im = self.image;
        let (mut own, mut seen) = (0usize, 0usize);
        for row in rect.y0..=rect.y1 {
            let in_rows = (im.y0..=im.y1).contains(&row);
            let off = row as usize * w;
            for col in rect.x0..=rect.x1 {
                let k = off + col as usize;
                let d = self.alone[k];
                if d.is_finite() {
                    own += 1;
                    if in_rows && (im.x0..=im.x1).contains(&col) {
                        let front = d <= self.scene[k];
                        let occluded = observed.is_some_and(|(obs, tol)| {
                            let i = (row - im.y0) as usize * self.camera.width as usize
                                + (col - im.x0) as usize;
                            let o = obs[i];
                            o.is_finite() && o > 0.0 && o < d - tol
                        });
                        seen += usize::from(front && !occluded);
                    }
                }
            }
        }
        if own > 0 {
            seen as f64 / own as f64
        } else if rect.intersect(&im).is_some() {
            // Too small to cover a pixel centre at this resolution but in
            // the image: nothing can be said, count it as visible.
            1.0
        } else {
            0.0
        }
    }

    /// Every box's visible fraction, in `boxes` order. A box too small to
    /// cover any pixel centre inside the image counts as fully visible;
    /// one entirely outside the canvas or behind the camera as invisible.
    pub fn fractions(&mut self, boxes: &[Posed], statics: &[Posed]) -> Vec<f64> {
        self.render_scene(boxes, statics);
        boxes.iter().map(|(s, p)| self.fraction(s, p)).collect()
    }

    /// Every box's visible fraction among `boxes` alone, where in addition a
    /// pixel counts as hidden if `observed` (a depth image, metres, at this
    /// check's camera; 0, NaN or ∞ = no reading) is more than `tolerance`
    /// metres nearer than the box there: something that is not one of the
    /// boxes (an untracked occluder) stands in front of it. A tracker knows
    /// its objects and the observation but not the rest of the scene; this
    /// is how it can tell a hidden object from a lost one.
    pub fn fractions_observed(
        &mut self,
        boxes: &[Posed],
        observed: &[f32],
        tolerance: f32,
    ) -> Result<Vec<f64>, RenderError> {
        if observed.len() != self.camera.pixel_count() {
            return Err(RenderError::Invalid {
                field: "observed".into(),
                reason: format!(
                    "{} depth values for a {}×{} camera",
                    observed.len(),
                    self.camera.width,
                    self.camera.height
                ),
            });
        }
        self.render_scene(boxes, &[]);
        Ok(boxes
            .iter()
            .map(|(s, p)| self.fraction_with(s, p, Some((observed, tolerance))))
            .collect())
    }

    /// Whether every box is at least `min` visible. Checks `first` first
    /// (the box that just moved is the likeliest to fail) and stops at the
    /// first box below `min`.
    pub fn all_at_least(
        &mut self,
        boxes: &[Posed],
        statics: &[Posed],
        min: f64,
        first: usize,
    ) -> bool {
        self.render_scene(boxes, statics);
        let order = std::iter::once(first)
            .filter(|&i| i < boxes.len())
            .chain((0..boxes.len()).filter(|&i| i != first));
        for i in order {
            let (s, p) = boxes[i];
            if self.fraction(&s, &p) < min {
                return false;
            }
        }
        true
    }

    /// The padding of the canvas on each side, pixels (columns, rows).
    pub fn padding(&self) -> (u32, u32) {
        self.pad
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(edge: f64) -> Shape {
        Shape::Box {
            size: [edge, edge, edge],
        }
    }

    #[test]
    fn occlusion_and_leaving_the_image_both_hide() {
        let cam = Camera::KINECT_V1.downsample(4);
        let mut check = VisibilityCheck::new(&cam).unwrap();
        let front = (cube(0.2), Isometry3::translation(0.0, 0.0, 1.0));
        let back = (cube(0.2), Isometry3::translation(0.0, 0.0, 2.0));
        let v = check.fractions(&[front, back], &[]);
        assert!((v[0] - 1.0).abs() < 1e-12, "{v:?}");
        // The far box's silhouette is a quarter of the near one's, centred
        // on it: entirely hidden.
        assert_eq!(v[1], 0.0, "{v:?}");
        // Moved right by half its own width: about half visible.
        let half = (cube(0.2), Isometry3::translation(0.1 * 2.0, 0.0, 2.0));
        let v = check.fractions(&[front, half], &[]);
        assert!((v[1] - 0.5).abs() < 0.15, "{v:?}");
        // A box straddling the right image border: about half of its
        // silhouette is outside the image, and that counts as hidden.
        let x = (cam.width as f64 - 1.0 - cam.cx) / cam.fx * 1.5;
        let edge = (cube(0.2), Isometry3::translation(x, 0.0, 1.5));
        let v = check.fractions(&[edge], &[]);
        assert!((v[0] - 0.5).abs() < 0.15, "{v:?}");
        // Wholly outside the canvas: invisible.
        let gone = (cube(0.2), Isometry3::translation(100.0, 0.0, 1.5));
        assert_eq!(check.fractions(&[gone], &[]), vec![0.0]);
        // all_at_least agrees with fractions and stops early.
        let before = check.stats();
        assert!(!check.all_at_least(&[front, back], &[], 0.5, 1));
        let after = check.stats();
        assert_eq!(after.scene_renders - before.scene_renders, 1);
        assert_eq!(after.silhouette_renders - before.silhouette_renders, 1);
        assert!(check.all_at_least(&[front, half], &[], 0.3, 0));
    }

    #[test]
    fn an_unknown_occluder_in_the_observation_hides_too() {
        let cam = Camera::KINECT_V1.downsample(8);
        let mut check = VisibilityCheck::new(&cam).unwrap();
        let b = (cube(0.3), Isometry3::translation(0.0, 0.0, 1.5));
        let far = vec![3.0f32; cam.pixel_count()];
        assert_eq!(
            check.fractions_observed(&[b], &far, 0.05).unwrap(),
            vec![1.0]
        );
        // No readings at all: nothing is known to be in front.
        let none = vec![0.0f32; cam.pixel_count()];
        assert_eq!(
            check.fractions_observed(&[b], &none, 0.05).unwrap(),
            vec![1.0]
        );
        // A screen at 1 m over the left half of the image hides about half.
        let mut half = far.clone();
        for r in 0..cam.height as usize {
            for c in 0..(cam.width as usize / 2) {
                half[r * cam.width as usize + c] = 1.0;
            }
        }
        let v = check.fractions_observed(&[b], &half, 0.05).unwrap();
        assert!((v[0] - 0.5).abs() < 0.15, "{v:?}");
        // Depth at the box's own surface is not an occluder.
        let own = vec![1.35f32; cam.pixel_count()];
        assert_eq!(
            check.fractions_observed(&[b], &own, 0.05).unwrap(),
            vec![1.0]
        );
        assert!(check.fractions_observed(&[b], &own[1..], 0.05).is_err());
    }

    #[test]
    fn reduced_picks_the_documented_resolution() {
        let c = VisibilityCheck::reduced(&Camera::KINECT_V1).unwrap();
        assert_eq!((c.camera().width, c.camera().height), (160, 120));
        let small = Camera::KINECT_V1.downsample(2);
        let c = VisibilityCheck::reduced(&small).unwrap();
        assert_eq!((c.camera().width, c.camera().height), (160, 120));
        let tiny = Camera::KINECT_V1.downsample(8);
        let c = VisibilityCheck::reduced(&tiny).unwrap();
        assert_eq!((c.camera().width, c.camera().height), (80, 60));
        assert_eq!(c.padding(), (80, 60));
    }
}
