//! `kinect-sim`: turns the ideal depth of a scene into what a Kinect v1
//! (structured light, 640×480, f = 580 px, projector 7.5 cm along +x)
//! would report.
//!
//! Effects, each switchable in [`KinectConfig`] (defaults from the authors'
//! simulator for the CPF box experiments):
//! - **projector shadows**: no reading where the projector cannot see the
//!   surface; every object and the background shadow each other
//!   ([`shadow`], from the camera depth alone by warping rows);
//! - **1/8-pixel disparity quantisation**: depth comes in levels
//!   `z = f·b/(k/8)`, about `z²/348` m apart;
//! - **edge and thin-structure dropout**: a 9×9 window over a fixed
//!   speckle-dot pattern with the authors' acceptance rule ([`dropout`],
//!   [`dots`]);
//! - **disparity noise**: high-frequency Perlin noise (and optional
//!   Gaussian), new every frame ([`noise`]);
//! - **valid range** [0.5, 6.0] m and optional lateral jitter.
//!
//! Start with [`KinectSim`]:
//!
//! ```
//! use depth_render::{Camera, NO_SURFACE};
//! use kinect_sim::{KinectConfig, KinectSim};
//!
//! let camera = Camera::KINECT_V1;
//! let sim = KinectSim::new(KinectConfig::default(), camera)?;
//! let ideal = vec![1.25f32; camera.pixel_count()]; // a wall at 1.25 m
//! let frame0 = sim.simulate(&ideal, 42, 0)?;
//! let seen = frame0.iter().filter(|z| **z != NO_SURFACE).count();
//! assert!(seen > camera.pixel_count() * 9 / 10);
//! // Same seed and frame, same output; another frame, other noise.
//! assert_eq!(frame0, sim.simulate(&ideal, 42, 0)?);
//! assert_ne!(frame0, sim.simulate(&ideal, 42, 1)?);
//! # Ok::<(), kinect_sim::KinectError>(())
//! ```
//!
//! Depth images are `f32` metres of camera z, row-major, with
//! [`depth_render::NO_SURFACE`] (+∞) where nothing is seen (input) or the
//! sensor gives no reading (output). Configurations load from RON with
//! [`KinectConfig::load`]; any field left out takes its default.

#![forbid(unsafe_code)]

pub mod config;
pub mod dots;
pub mod dropout;
pub mod error;
mod fastmath;
mod hash;
pub mod noise;
pub mod shadow;
pub mod sim;

pub use config::KinectConfig;
pub use error::KinectError;
pub use shadow::projector_shadow_mask;
pub use sim::{KinectSim, Workspace};
