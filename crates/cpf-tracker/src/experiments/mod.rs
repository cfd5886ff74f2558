//! The paper's experiments: each module runs one study end to end and writes
//! its CSVs and plots.

pub mod block_order;
pub mod boxes;
pub mod consistency;
pub mod linear_gaussian;
