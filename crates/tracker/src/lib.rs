//! `tracker`: rigid multi-box tracking in depth video with the Coordinate
//! Particle Filter (Wüthrich et al., ICRA 2015), and everything around it.
//!
//! The pieces, bottom up:
//! - [`pose`], [`process`]: 6-vector pose increments about a box's centre,
//!   weighted pose averaging, and the authors' process model
//!   (v' = 0.8·v + σ⊙w, pose' = pose + v');
//! - [`likelihood`]: the robust per-pixel depth likelihood with the
//!   Rao-Blackwellised occlusion probability per pixel and particle;
//! - [`rigid_model`]: the [`cpf::Model`] of N boxes, with a full and an
//!   incremental (re-render only what a block moved) likelihood;
//! - [`gpu_scoring`]: the same full likelihood with every particle rendered
//!   in one wgpu batch per block (`--renderer wgpu`);
//! - [`sequence`]: depth sequences on disk (`sequence.ron` + 16-bit PNGs);
//! - [`simulate`]: moving, non-interpenetrating boxes rendered by
//!   `depth-render` and passed through `kinect-sim`;
//! - [`track`]: run a filter over a sequence, [`metrics`] to score it,
//!   [`overlay`] to draw it;
//! - [`experiments`] (the paper's linear-Gaussian study and box experiment)
//!   and [`plot`]; [`atomic`] writes every result file via a temporary name;
//!   [`team`] runs the per-block particle loops on spinning threads.
//!
//! Start with [`track::track_sequence`] on a [`sequence::Sequence`]; the
//! `cpf-tracker` binary is a thin command-line layer over these modules.

pub mod atomic;
pub mod experiments;
pub mod gpu_scoring;
pub mod likelihood;
pub mod metrics;
pub mod overlay;
pub mod plot;
pub mod pose;
pub mod process;
pub mod rigid_model;
pub mod sequence;
pub mod simulate;
mod spans;
pub mod team;
#[cfg(test)]
mod test_scene;
mod tiles;
pub mod track;
