//! Tensor operations the models share that Burn does not provide as needed.

pub mod chunked_select;

pub use chunked_select::{SELECT_CHUNK, select_rows};
