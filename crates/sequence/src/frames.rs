//! Depth input as a trait: [`DepthFrames`], what the tracker consumes.
//!
//! A recorded [`Sequence`](crate::Sequence) is one source of depth frames;
//! [`InMemoryFrames`] (frames already in memory, e.g. from a simulator or a
//! camera driver) is another. A new input format (a ROS 2 bag, a BOP scene)
//! implements [`DepthFrames`] and nothing else has to change.

use depth_render::Camera;

use crate::SequenceError;

/// The origin named in errors about [`InMemoryFrames`].
const IN_MEMORY: &str = "<in-memory frames>";

/// A finite run of time-stamped depth frames seen by one camera.
///
/// **Depth convention** (every implementation keeps it): frame `i` is
/// `camera().width × camera().height` values, row-major, camera z in
/// metres as `f32`, at full resolution; a pixel without a reading is
/// [`depth_render::NO_SURFACE`] (+∞) — what [`crate::Sequence::load_frame`]
/// gives for a PNG value of 0. Time stamps are seconds and strictly
/// increasing.
///
/// `Sync` so that a tracking run may read frames from inside a rayon pool.
pub trait DepthFrames: Sync {
    /// The full-resolution camera of every frame.
    fn camera(&self) -> &Camera;
    /// Number of frames.
    fn frame_count(&self) -> usize;
    /// Time stamp of frame `i` in seconds (`i < frame_count()`).
    fn time(&self, i: usize) -> f64;
    /// Depth of frame `i` (see the trait docs for the convention); an
    /// error names the frame and, where there is one, the file.
    fn frame(&self, i: usize) -> Result<Vec<f32>, SequenceError>;
}

impl DepthFrames for crate::Sequence {
    fn camera(&self) -> &Camera {
        crate::Sequence::camera(self)
    }

    fn frame_count(&self) -> usize {
        crate::Sequence::frame_count(self)
    }

    fn time(&self, i: usize) -> f64 {
        self.times()[i]
    }

    fn frame(&self, i: usize) -> Result<Vec<f32>, SequenceError> {
        self.load_frame(i)
    }
}

/// Depth frames held in memory, as given (no quantisation: unlike
/// [`crate::Sequence::in_memory`], the values are kept exactly).
#[derive(Debug, Clone)]
pub struct InMemoryFrames {
    camera: Camera,
    times: Vec<f64>,
    frames: Vec<Vec<f32>>,
}

impl InMemoryFrames {
    /// Frames `frames` (the [`DepthFrames`] convention) at `times`, seen by
    /// `camera`. Checks the camera, that there is one time per frame, that
    /// the times are finite and strictly increasing and that every frame
    /// has the camera's pixel count.
    pub fn new(
        camera: Camera,
        times: Vec<f64>,
        frames: Vec<Vec<f32>>,
    ) -> Result<Self, SequenceError> {
        camera
            .validate()
            .map_err(|e| crate::from_render(IN_MEMORY, e))?;
        if times.len() != frames.len() {
            return Err(SequenceError::invalid(
                IN_MEMORY,
                "frames",
                format!(
                    "{} depth images for {} time stamps",
                    frames.len(),
                    times.len()
                ),
            ));
        }
        for (i, &t) in times.iter().enumerate() {
            if !t.is_finite() || (i > 0 && t <= times[i - 1]) {
                return Err(SequenceError::invalid(
                    IN_MEMORY,
                    format!("times[{i}]"),
                    format!("must be finite and after the previous time, got {t}"),
                ));
            }
        }
        let n = camera.pixel_count();
        if let Some((i, f)) = frames.iter().enumerate().find(|(_, f)| f.len() != n) {
            return Err(SequenceError::depth(
                IN_MEMORY,
                i,
                format!(
                    "has {} values but the camera is {}×{} = {n}",
                    f.len(),
                    camera.width,
                    camera.height
                ),
            ));
        }
        Ok(InMemoryFrames {
            camera,
            times,
            frames,
        })
    }

    /// The frames of `source` read into memory (e.g. a [`crate::Sequence`]'s
    /// decoded PNGs).
    pub fn read_all(source: &impl DepthFrames) -> Result<Self, SequenceError> {
        let n = source.frame_count();
        let frames = (0..n).map(|i| source.frame(i)).collect::<Result<_, _>>()?;
        InMemoryFrames::new(
            *source.camera(),
            (0..n).map(|i| source.time(i)).collect(),
            frames,
        )
    }
}

impl DepthFrames for InMemoryFrames {
    fn camera(&self) -> &Camera {
        &self.camera
    }

    fn frame_count(&self) -> usize {
        self.frames.len()
    }

    fn time(&self, i: usize) -> f64 {
        self.times[i]
    }

    fn frame(&self, i: usize) -> Result<Vec<f32>, SequenceError> {
        self.frames
            .get(i)
            .cloned()
            .ok_or(SequenceError::FrameIndex {
                index: i,
                count: self.frames.len(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::KINECT_V1.downsample(80)
    }

    #[test]
    fn in_memory_frames_are_checked_and_returned_as_given() {
        let c = cam();
        let n = c.pixel_count();
        let f = InMemoryFrames::new(
            c,
            vec![0.0, 0.5],
            vec![vec![1.25; n], vec![f32::INFINITY; n]],
        )
        .unwrap();
        assert_eq!(f.frame_count(), 2);
        assert_eq!(f.time(1), 0.5);
        assert_eq!(f.frame(0).unwrap(), vec![1.25; n]);
        assert!(matches!(
            f.frame(2),
            Err(SequenceError::FrameIndex { index: 2, count: 2 })
        ));
        let e = InMemoryFrames::new(c, vec![0.0], vec![vec![1.0; n - 1]]).unwrap_err();
        assert!(e.to_string().contains("frame 0"), "{e}");
        let e = InMemoryFrames::new(c, vec![0.0, 0.0], vec![vec![1.0; n]; 2]).unwrap_err();
        assert!(e.to_string().contains("times[1]"), "{e}");
        let e = InMemoryFrames::new(c, vec![0.0], vec![]).unwrap_err();
        assert!(e.to_string().contains("frames"), "{e}");
    }
}
