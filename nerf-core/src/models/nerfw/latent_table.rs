//! Per-image latent codes (generative latent optimisation, Bojanowski et al. 2018, as NeRF in
//! the Wild uses it): one learned row per training image, looked up by the image each ray
//! comes from. Initialised `N(0, LATENT_INIT_STD²)` on the CPU from a seed, so small that a
//! fresh model renders every image alike.

use burn::module::Param;
use burn::prelude::*;

use crate::ops::chunked_select::select_rows;
use nerf_data::Rng;

/// Standard deviation of the initial latents.
pub const LATENT_INIT_STD: f64 = 0.1;

/// `[images, dim]` learned latents.
#[derive(Module, Debug)]
pub struct LatentTable {
    pub latents: Param<Tensor<2>>,
}

impl LatentTable {
    /// `images` latents of `dim` values drawn from `seed`.
    pub fn new(images: usize, dim: usize, seed: u64, device: &Device) -> Self {
        let mut rng = Rng::new(seed, 0x0067_6c6f); // stream "glo"
        let values: Vec<f32> = (0..images.max(1) * dim).map(|_| (rng.normal() * LATENT_INIT_STD) as f32).collect();
        Self { latents: Param::from_tensor(Tensor::from_data(TensorData::new(values, [images.max(1), dim]), device)) }
    }

    /// Latent size.
    pub fn dim(&self) -> usize {
        self.latents.val().dims()[1]
    }

    /// Number of images.
    pub fn images(&self) -> usize {
        self.latents.val().dims()[0]
    }

    /// The latents of `images` (one image index per row), with gradients to the table.
    ///
    /// # Shapes
    /// - returns `[images.len(), dim]`
    pub fn rows(&self, images: &[i32]) -> Tensor<2> {
        select_rows(self.latents.val(), images)
    }

    /// `[dim]` the mean latent (NeRF-W's choice for a view with no image of its own).
    pub fn mean(&self) -> Tensor<1> {
        let d = self.dim();
        self.latents.val().mean_dim(0).reshape([d])
    }
}
