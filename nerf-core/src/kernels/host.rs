//! Plain-Rust access to backend tensors, for the CPU implementations of the fused ops.

use std::future::Future;

use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, TensorMetadata};
use burn::tensor::{DType, TensorData};
use rayon::prelude::*;

/// Drives a backend's read future to completion on this thread (the CPU backends' futures are
/// ready at once; a GPU backend's when its queue has run, the thread parked meanwhile).
pub(crate) fn block_on<F: Future>(future: F) -> F::Output {
    pollster::block_on(future)
}

/// The values of a float tensor, as `f32`, in row-major order.
pub(crate) fn read_f32<B: Backend>(tensor: FloatTensor<B>) -> Vec<f32> {
    let data = block_on(B::float_into_data(tensor)).expect("a tensor the backend can read back");
    data.convert::<f32>().try_into_vec::<f32>().expect("f32 values")
}

/// A float tensor of `shape` holding `values` on `device`.
pub(crate) fn write_f32<B: Backend>(values: Vec<f32>, shape: [usize; 2], device: &B::Device) -> FloatTensor<B> {
    B::float_from_data(TensorData::new(values, shape), device)
}

/// `len` zeros written on rayon's threads: a large `vec![0.0; len]` is one thread's `memset`
/// (allocator memory is reused, so the pages are not fresh), which left the other core idle
/// for a few percent of a fused ngp step. For the outputs the ops then overwrite.
pub(crate) fn par_zeros(len: usize) -> Vec<f32> {
    let mut out = Vec::new();
    (0..len).into_par_iter().map(|_| 0f32).collect_into_vec(&mut out);
    out
}

/// The dimensions of a 2D float tensor.
pub(crate) fn dims2<B: Backend>(tensor: &FloatTensor<B>) -> [usize; 2] {
    let shape = tensor.shape();
    [shape[0], shape[1]]
}

/// A Flex tensor's values in place, when it holds contiguous `f32`s (Flex keeps its tensors in
/// host memory, so the CPU implementations read them without a copy).
pub(crate) fn flex_f32(tensor: &FlexTensor) -> Option<&[f32]> {
    (tensor.dtype() == DType::F32).then(|| tensor.as_slice::<f32>()).flatten()
}
