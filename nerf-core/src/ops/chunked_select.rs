//! `select` along dimension 0 in chunks of at most [`SELECT_CHUNK`] indices.
//!
//! Burn 0.22.1's wgpu backend applies only the first 65 535 indices in the backward pass of
//! `select` (the scatter-add into the source): measured on Mesa lavapipe, the gradient of
//! `t.select(0, idx).sum()` counts 65 535 picks for any `idx` longer than that, while the
//! forward pass is right. The hash encoding picks millions of rows per batch and the packed
//! renderer tens of thousands, so both select through this helper, which splits the indices
//! and concatenates the parts (same values, same gradients on every backend; on the CPU
//! backends the split costs nothing measurable). `tests/tests/ngp.rs` pins it on all
//! backends with 200 000 picks.

use burn::prelude::*;

/// Most indices per `select` call.
pub const SELECT_CHUNK: usize = 65_535;

/// `source.select(0, indices)`, split into chunks of at most [`SELECT_CHUNK`] indices.
///
/// # Shapes
/// - `source`: `[rows, …]` → `[indices.len(), …]`
pub fn select_rows<const D: usize>(source: Tensor<D>, indices: &[i32]) -> Tensor<D> {
    let device = source.device();
    let pick = |part: &[i32]| {
        let idx = Tensor::<1, Int>::from_data(TensorData::new(part.to_vec(), [part.len()]), &device);
        source.clone().select(0, idx)
    };
    if indices.len() <= SELECT_CHUNK {
        return pick(indices);
    }
    Tensor::cat(indices.chunks(SELECT_CHUNK).map(pick).collect(), 0)
}
