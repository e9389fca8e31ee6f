//! The fused ops as CubeCL kernels, for Burn's `Cube` backend (wgpu here, through Mesa's
//! lavapipe on the CPU; CUDA, ROCm, Metal or Vulkan unchanged on a GPU): the tensors stay on the
//! device, nothing is read back.
//!
//! | file | kernels |
//! |---|---|
//! | [`frequency_encode`] | the positional encoding, a unit per output value (backward: per input value) |
//! | [`hash_encode`] | the hash encoding's forward (one unit per point and level) and its backward scatter-add |
//! | [`packed_composite`] | the packed composite's forward and backward, one unit per ray |
//! | [`ray_march`] | ray marching through the occupancy grid (count, fill) and early termination's counts, per ray |
//!
//! Scatter-adds into a shared buffer use the adapter's float atomic add where it has one
//! (CUDA; Vulkan drivers with `VK_EXT_shader_atomic_float`, lavapipe among them) and a
//! compare-and-swap loop on the value's bits where it does not ([`AtomicAdd`]); the tests run
//! both on lavapipe.

pub mod frequency_encode;
pub mod hash_encode;
pub mod packed_composite;
pub mod ray_march;

use burn::backend::DispatchDevice;
use burn::prelude::Device;
use burn::tensor::{DType, Shape};
use burn_cubecl::cubecl::calculate_cube_count_elemwise;
use burn_cubecl::cubecl::client::Client;
use burn_cubecl::cubecl::features::AtomicUsage;
use burn_cubecl::cubecl::ir::{ElemType, FloatKind, Type};
use burn_cubecl::cubecl::prelude::{BufferArg, CubeCount, CubeDim, CubeElement};
use burn_cubecl::tensor::CubeTensor;

use crate::kernels::AtomicAdd;

/// Whether the client's adapter adds `f32`s atomically in global memory.
fn adds_f32_atomically(client: &Client) -> bool {
    client.properties().atomic_type_usage(Type::atomic(ElemType::Float(FloatKind::F32))).contains(AtomicUsage::Add)
}

/// For a device of the `Cube` backend, whether its adapter adds `f32`s atomically (what
/// [`AtomicAdd::Auto`] picks); `None` for the CPU backends.
pub fn float_atomic_add(device: &Device) -> Option<bool> {
    match device.as_dispatch() {
        DispatchDevice::Cube(device) => Some(adds_f32_atomically(&device.client())),
        _ => None,
    }
}

/// Whether `device` is one of the `Cube` backend's (wgpu, CUDA, …), autodiff or not.
pub fn is_cube(device: &Device) -> bool {
    matches!(device.clone().inner().as_dispatch(), DispatchDevice::Cube(_))
}

/// Whether a scatter-add on `tensor`'s device runs with the float atomic add (`true`) or the
/// compare-and-swap loop (`false`).
pub(crate) fn native_atomics(mode: AtomicAdd, tensor: &CubeTensor) -> bool {
    match mode {
        AtomicAdd::Auto => adds_f32_atomically(&tensor.client),
        AtomicAdd::CompareExchange => false,
    }
}

/// Whether every tensor holds `f32`s (the kernels' type; others take the host path).
pub(crate) fn all_f32(tensors: &[&CubeTensor]) -> bool {
    tensors.iter().all(|t| t.dtype == DType::F32)
}

/// `values` uploaded to `like`'s device as a 1-D tensor of `dtype` (the kernels' small
/// inputs from the host: a level table, a packed layout, frequencies).
pub(crate) fn upload<E: CubeElement>(like: &CubeTensor, values: &[E], dtype: DType) -> CubeTensor {
    let handle = like.client.create_from_slice(E::as_bytes(values));
    CubeTensor::new_contiguous(like.client.clone(), like.device.clone(), Shape::new([values.len()]), handle, dtype)
}

/// Workgroups and their size for `units` units of one thread each (CubeCL's element-wise
/// choice; past 65 535 workgroups it spreads them over a second grid dimension).
pub(crate) fn launch_dims(client: &Client, units: usize) -> (CubeCount, CubeDim) {
    let cube_dim = CubeDim::new(client, units);
    (calculate_cube_count_elemwise(client, units, cube_dim), cube_dim)
}

/// The whole of a contiguous tensor as a kernel's buffer argument. Giving a kernel a raw
/// buffer is `unsafe` (a wrong length reads out of bounds), and this is the one place the
/// kernels do it: with the element count of the tensor the buffer belongs to.
#[allow(unsafe_code)]
pub(crate) fn buffer(tensor: &CubeTensor) -> BufferArg {
    // SAFETY: the tensor is contiguous and holds exactly `num_elements` values.
    unsafe { BufferArg::from_raw_parts(tensor.handle.clone(), tensor.meta.num_elements()) }
}
