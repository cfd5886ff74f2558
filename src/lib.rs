//! `cpf-suite`: the workspace's root package. It holds no code of its own —
//! only the end-to-end tests in `tests/` (which run the built `cpf-tracker`
//! binary) and the criterion benchmarks in `benches/` that span crates.
//! Start with the crates: `cpf` (filters), `depth-render` (renderer),
//! `kinect-sim` (sensor simulator) and `tracker` (models, CLI).
