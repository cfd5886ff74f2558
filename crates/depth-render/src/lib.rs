//! `depth-render`: a headless batch depth renderer for box scenes, with a
//! CPU rasteriser and a wgpu backend behind one API.
//!
//! The tracker's engine: every likelihood evaluation renders a hypothesis.
//! A *batch* is many hypotheses that share a camera and a shape list but
//! differ in poses; it renders into a caller-owned buffer, one
//! `width × height` tile per hypothesis.
//!
//! Conventions (shared with the whole workspace): OpenCV camera frame (x
//! right, y down, z forward); pixel `(col, row)` samples the ray through
//! `((col − cx)/fx, (row − cy)/fy, 1)` — pixel centres at integer
//! coordinates; depth is camera z in metres, [`NO_SURFACE`] (`+∞`) where
//! nothing renders; poses are camera-from-object isometries (f32 or f64).
//!
//! # Where to start
//! - [`Renderer::new`] with a [`BackendChoice`] (`Auto`, `Cpu`, `Wgpu`) and
//!   the [`BatchRenderer`] method `render_batch`.
//! - [`Rasterizer`] for single-hypothesis CPU renders restricted to a
//!   [`PixelRect`], and [`footprint`] for the rectangle an object covers —
//!   the tools of incremental likelihoods; allocation-free and callable from
//!   your own rayon loops.
//! - [`Scene`] for RON scene files, [`png`] for 16-bit depth PNGs.
//!
//! ```
//! use depth_render::{BackendChoice, BatchRenderer, Camera, Renderer, Shape, NO_SURFACE};
//! use nalgebra::Isometry3;
//!
//! let camera = Camera::KINECT_V1.downsample(8); // 80×60
//! let shapes = [Shape::Box { size: [0.2, 0.2, 0.2] }];
//! // Two hypotheses of one box: 1.0 m and 1.5 m in front of the camera.
//! let poses = [Isometry3::translation(0.0, 0.0, 1.1), Isometry3::translation(0.0, 0.0, 1.6)];
//! let mut renderer = Renderer::new(BackendChoice::Cpu)?;
//! let mut depth = vec![0.0f32; 2 * camera.pixel_count()];
//! renderer.render_batch(&camera, &shapes, &poses, &mut depth)?;
//! let centre = (30 * 80 + 40) as usize;
//! assert!((depth[centre] - 1.0).abs() < 1e-6);
//! assert!((depth[camera.pixel_count() + centre] - 1.5).abs() < 1e-6);
//! assert_eq!(depth[0], NO_SURFACE);
//! # Ok::<(), depth_render::RenderError>(())
//! ```

pub mod atomic;
pub mod backend;
pub mod batch;
pub mod camera;
pub mod cpu;
pub mod error;
pub mod geometry;
#[cfg(feature = "wgpu")]
pub mod gpu;
pub mod png;
pub mod pose;
pub mod raster;
pub mod rect;
pub mod scene;
pub mod visibility;

pub use backend::{Backend, BackendChoice, BackendInfo, BatchRenderer, Renderer};
pub use camera::Camera;
pub use cpu::CpuRenderer;
pub use error::RenderError;
#[cfg(feature = "wgpu")]
pub use gpu::WgpuRenderer;
pub use pose::{PoseMatrix, RenderPose};
pub use raster::{PreparedBox, Rasterizer, Z_NEAR, footprint};
pub use rect::PixelRect;
pub use scene::{QuaternionPoseDef, Scene, SceneDef, SceneObjectDef, Shape};

/// The depth value meaning "no surface" in in-memory depth images
/// (`f32::INFINITY`). On disk (16-bit PNG) "no surface" is 0.
pub const NO_SURFACE: f32 = f32::INFINITY;
