//! `cpf-tracker`: the command line of the CPF depth tracker, and the parts
//! of it other programs may want — the paper's experiments ([`experiments`]:
//! the linear-Gaussian study and the 1–12 box experiment, each writing its
//! CSVs and plots), the plots themselves ([`plot`]), the tracking overlays
//! ([`overlay`]), the one way it writes CSV ([`csv_io`]) and the rows of
//! the experiments' CSV files ([`rows`]).
//!
//! The binary (`src/bin/cpf-tracker`) is a thin clap layer over these
//! modules and the library crates below them: `tracker` (the model and the
//! track loop), `sequence` (the on-disk format), `scene-sim` (simulated
//! scenes), `kinect-sim` and `depth-render`.

#![forbid(unsafe_code)]

pub mod csv_io;
pub mod experiments;
pub mod overlay;
pub mod plot;
pub mod rows;
