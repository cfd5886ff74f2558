//! `tracker`: the tracking model — rigid multi-box tracking in depth video
//! with the Coordinate Particle Filter (Wüthrich et al., ICRA 2015).
//!
//! The pieces, bottom up:
//! - [`pose`], [`process`]: 6-vector pose increments about a box's centre,
//!   weighted pose averaging, and the authors' process model
//!   (v' = 0.8·v + σ⊙w, pose' = pose + v');
//! - [`likelihood`]: the robust per-pixel depth likelihood with the
//!   Rao-Blackwellised occlusion probability per pixel and particle;
//! - [`kinematics`]: what a particle is made of — [`kinematics::FreeBoxes`]
//!   (independent boxes, the box experiment) or [`articulated::Articulated`]
//!   (kinematic trees: robots tracked by their joint coordinates, a damped
//!   velocity or a Wiener process per joint reflected at the limits, forward kinematics posing
//!   the link boxes);
//! - [`depth_model`]: the [`cpf::Model`] `DepthModel<K>` of the boxes of any
//!   [`kinematics::Kinematics`] `K` (one model for boxes and robots: the
//!   likelihood, caches and incremental evaluation are shared), scored along one
//!   [`depth_model::Scoring`] path chosen when it is built: incremental CPU
//!   (re-render only what a block moved), full CPU, or a batch renderer
//!   (every particle rendered in one wgpu batch per block, [`batch`]);
//! - [`team`] runs the per-block particle loops on spinning threads;
//! - [`track`]: run a filter over a [`sequence::Sequence`] of boxes,
//!   [`metrics`] to score it against ground truth, [`recovery`] to detect
//!   lost boxes and re-spread their particles; [`track_robot`]: the same
//!   for robots, with joint and end-effector errors; [`synthetic`]: a small
//!   robot scene for tests and benchmarks.
//!
//! [`acquire`]: boxes placed by the detector (`box_detect`) where their pose
//! is unknown — at the start of a run without initial poses, and when a box
//! is lost or long hidden (a mixture proposal about the hypotheses).
//!
//! [`fine`]: finer observations where a robot's links are small (a region
//! about each hand scored at a finer resolution too, as views of the
//! model, [`depth_model::ViewSpec`]).
//!
//! [`filter_spec::FilterSpec`] names a filter and its blocks (`pf`, `cpf`,
//! `cpf-object`, `cpf-split`, `cpf-limb`) for every caller.
//!
//! [`stream`]: the streaming tracker, [`stream::Tracker::step`] one frame at a
//! time for every scene (boxes, robots, both), and [`stream::track`], the one
//! per-frame loop over any [`sequence::DepthFrames`].
//!
//! Start with [`stream::Tracker`] (one frame at a time), [`stream::track`]
//! (a whole run, streamed), or [`track::track_sequence`] and
//! [`track::track_frames`] (a whole run of any scene, every frame kept in
//! one [`track::TrackResult`]). Reading and writing sequences is
//! the `sequence` crate's job, simulating them `scene-sim`'s, and the
//! command line, experiments and plots `cpf-tracker`'s.

pub mod acquire;
pub mod articulated;
pub mod batch;
pub mod config;
pub mod depth_model;
pub mod filter_spec;
pub mod fine;
pub mod kinematics;
pub mod likelihood;
pub mod metrics;
pub mod pose;
pub mod process;
pub mod recovery;
mod rigid_state;
pub mod scene;
mod spans;
pub mod stream;
pub mod synthetic;
pub mod team;
#[cfg(test)]
mod test_scene;
mod tiles;
pub mod track;
pub mod track_robot;
