//! `tracker`: rigid-body tracking with the CPF (being written).

pub mod sequence;
pub mod simulate;
pub mod likelihood;
pub mod metrics;
pub mod pose;
pub mod process;
pub mod rigid_model;
pub mod track;
pub mod experiments;
pub mod plot;
pub mod overlay;
