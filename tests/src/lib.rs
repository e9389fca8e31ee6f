//! Shared helpers for the cross-crate tests in `tests/tests/`.

pub mod colmap_writer;
mod support;

pub use support::{files_under, max_abs_diff, repo_root, require_wgpu, shared_data, tensor_values};
