//! `cpf-suite`: the workspace's root package. It holds no code of its own —
//! only the criterion benchmarks in `benches/` that span crates. The
//! end-to-end tests in `tests/` sit at the top level too but are compiled
//! as tests of `cpf-tracker` (so that they can run its built binary).
//! Start with the crates: `cpf` (filters), `depth-render` (renderer),
//! `kinect-sim` (sensor simulator), `sequence` (the on-disk format),
//! `tracker` (the tracking model), `scene-sim` (simulated scenes) and
//! `cpf-tracker` (the command line, experiments and plots).

#![forbid(unsafe_code)]
