//! The paper's experiments: each module runs one study end to end and writes
//! its CSVs and plots. [`shard`] holds what they share to spread their cells
//! over many processes (`--shard K/N`, `--merge`).

pub mod boxes;
pub mod linear_gaussian;
pub mod shard;
