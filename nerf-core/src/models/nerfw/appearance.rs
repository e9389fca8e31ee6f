//! Which per-image latents a render of a NeRF-W model uses. Models without latents ignore it.

use burn::prelude::*;

/// The latents a render uses.
#[derive(Debug, Clone)]
// One value per render call: boxing the tensor would save nothing worth an allocation.
#[allow(clippy::large_enum_variant)]
pub enum Appearance {
    /// Training: each ray's own image (`RayBatchCpu::image`) gives its appearance latent and,
    /// with a transient head, its transient field (the full NeRF-W composite).
    PerImage,
    /// Each ray's own appearance latent, the static field only (the transient warm-up).
    PerImageStatic,
    /// The mean of the training images' appearance latents; the static field only (a novel
    /// view has no transient objects).
    Mean,
    /// A given appearance latent `[appearance_dim]` (fitted to a held-out image); static only.
    Latent(Tensor<1>),
}

impl Appearance {
    /// Whether this render includes the transient field.
    pub fn transient(&self) -> bool {
        matches!(self, Self::PerImage)
    }
}
