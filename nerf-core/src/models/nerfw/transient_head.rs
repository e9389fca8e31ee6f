//! NeRF-W's transient head: an image-dependent field with its own density, colour and
//! uncertainty, fed the position's hash features and the image's transient latent.
//!
//! `[h(x), ℓ_τ] → MLP(width × depth) → [a, b₁..b₃, e]`, `σ_τ = softplus(a + TRANSIENT_DENSITY_SHIFT)`,
//! `c_τ = sigmoid(b)`, `β = softplus(e)` (the paper's activations; `β_min` is added after
//! compositing, see `render_packed_nerfw`).
//!
//! The shift: through a 3-unit box at `softplus(0) ≈ 0.69` a fresh transient is ~85 % opaque
//! and hides the static field; at `softplus(−4) ≈ 0.018` it is ~5 % opaque and has to grow
//! where the static field keeps failing. The shift alone does not stop the transient from
//! taking over at the start (measured on the procedural scene with β_min = 0.03: 10.2 dB with
//! or without it); the static-only warm-up (`model.nerfw.transient_warmup`) does (21.3 dB).

use burn::prelude::*;
use burn::tensor::activation::{sigmoid, softplus};

use crate::field::activation::{Activation, OutputActivation};
use crate::field::mlp::{Mlp, MlpConfig};
use crate::models::nerfw::composite::TransientSamples;
use crate::models::nerfw::latent_table::LatentTable;

/// Added to the transient density's pre-activation (`softplus(−4) ≈ 0.018`).
pub const TRANSIENT_DENSITY_SHIFT: f32 = -4.0;

/// The transient head.
#[derive(Module, Debug)]
pub struct TransientHead {
    pub latents: LatentTable,
    pub mlp: Mlp,
}

impl TransientHead {
    /// A head for `images` training images on `features`-dimensional position features.
    pub fn new(
        features: usize,
        images: usize,
        dim: usize,
        width: usize,
        depth: usize,
        seed: u64,
        device: &Device,
    ) -> Self {
        let mlp = MlpConfig::new(features + dim, 5)
            .with_width(width)
            .with_depth(depth)
            .with_activation(Activation::Relu)
            .with_output_activation(OutputActivation::None)
            .with_seed(seed)
            .init(device);
        Self { latents: LatentTable::new(images, dim, seed.wrapping_add(1), device), mlp }
    }

    /// # Shapes
    /// - `features`: `[n, F]` position features; `images`: `n` image indices
    pub fn forward(&self, features: Tensor<2>, images: &[i32]) -> TransientSamples {
        let n = images.len();
        let out = self.mlp.forward(Tensor::cat(vec![features, self.latents.rows(images)], 1)); // [n, 5]
        TransientSamples {
            sigma: softplus(out.clone().narrow(1, 0, 1) + TRANSIENT_DENSITY_SHIFT, 1.0).reshape([n]),
            rgb: sigmoid(out.clone().narrow(1, 1, 3)),
            beta: softplus(out.narrow(1, 4, 1), 1.0).reshape([n]),
        }
    }
}
