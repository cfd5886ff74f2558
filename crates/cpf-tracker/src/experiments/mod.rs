//! The paper's experiments: each module runs one study end to end and writes
//! its CSVs and plots. [`shard`] holds what they share to spread their cells
//! over many processes (`--shard K/N`, `--merge`).

pub mod ablation;
pub mod arm;
pub mod block_order;
pub mod boxes;
pub mod consistency;
pub mod linear_gaussian;
pub mod shard;
pub mod store;
