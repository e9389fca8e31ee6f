//! Fused operations as Burn backend extensions (`#[backend_extension]`, Burn's `extension`
//! feature): one trait per op, implemented for each backend the dispatch can select, with a
//! hand-written backward on `Autodiff`.
//!
//! | op | what |
//! |---|---|
//! | [`adam`] | one Adam step of a parameter in one pass (the optimiser's), in place on flex |
//! | [`dense`] | a fully connected layer, `act(x·W + b)`, its ReLU fused; on flex `gemm` in place |
//! | [`frequency_encode`] | NeRF's positional encoding in one pass; one `sin_cos` per input on the CPU |
//! | [`hash_encode`] | the hash encoding of device positions in one pass; its backward a scatter-add |
//! | [`packed_composite`] | volume rendering of packed samples, one pass per ray; its backward a reverse scan |
//! | [`ray_march`] | occupancy-grid ray marching on the device: a count pass, a fill pass, early termination's counts |
//! | `host` | reading and writing backend tensors from plain Rust, for the CPU implementations |
//! | [`cube`] | the CubeCL kernels the `Cube` backend (wgpu, CUDA, …) runs |
//!
//! The tensor-op paths stay beside them as their oracle and fallback (`model.kernels =
//! "tensor"`); the tests compare the two in values and gradients on every backend.

pub mod adam;
pub mod cube;
pub mod dense;
pub mod frequency_encode;
pub mod hash_encode;
pub(crate) mod host;
pub mod packed_composite;
pub mod ray_march;

pub use adam::{AdamOps, AdamStep, adam_step};
pub use dense::{DenseActivation, DenseOps, dense};
pub use frequency_encode::{FrequencyEncodeOps, FrequencyLayout, frequency_encode};
pub use hash_encode::{HashEncodeOps, hash_encode, hash_encode_table_grad};
pub use packed_composite::{PackedCompositeOps, PackedLayout, PackedRender, packed_composite, packed_composite_on};
pub use ray_march::{
    DeviceSamples, MarchGrid, RayMarchOps, ray_march_count, ray_march_fill, ray_transmittance_count, rays_tensor,
    starts_within_budget,
};

use serde::{Deserialize, Serialize};

/// `model.kernels`: which implementation runs the ops that have a fused one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Kernels {
    /// The fused ops of this module.
    #[default]
    Fused,
    /// Chains of Burn tensor ops and their autodiff: the oracle.
    Tensor,
}

impl std::fmt::Display for Kernels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Fused => "fused",
            Self::Tensor => "tensor",
        })
    }
}

/// How a GPU kernel's scatter-add (a backward pass into shared rows) adds floats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AtomicAdd {
    /// The adapter's float atomic add where it has one, else [`CompareExchange`](Self::CompareExchange).
    #[default]
    Auto,
    /// A compare-and-swap loop on the value's bits (every adapter has 32-bit integer atomics).
    CompareExchange,
}
