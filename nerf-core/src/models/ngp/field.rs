//! The instant-ngp field: an encoded position (the hash grid, or any [`SpatialEncoding`])
//! feeds a tiny density MLP; its outputs (the first is the raw log-density) plus the
//! spherical-harmonics encoding of the view direction feed a tiny colour MLP.
//!
//! `h(x) → MLP(density_width × density_depth) → [σ_raw, g₁…g_G]`, `σ = act(σ_raw)`;
//! `[σ_raw, g, SH₁₆(d)] → MLP(color_width × color_depth) → sigmoid → rgb`.
//!
//! NeRF in the Wild ([`NerfwFieldConfig`]): an appearance latent `ℓ_a` of the ray's image is
//! appended to the colour MLP's input only (`[σ_raw, g, SH₁₆(d), ℓ_a]`), so it can change
//! colour but never density; a [`TransientHead`] adds an image-dependent density, colour and
//! uncertainty from the encoded position `h(x)`.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::encoding::{HashEncodingConfig, SH_COEFFICIENTS, SpatialEncoding, SpatialEncodingConfig, SpatialPoints};
use crate::field::activation::{Activation, DensityActivation, FieldOutput, OutputActivation};
use crate::field::mlp::{Mlp, MlpConfig};
use crate::models::nerfw::appearance::Appearance;
use crate::models::nerfw::composite::TransientSamples;
use crate::models::nerfw::field_config::NerfwFieldConfig;
use crate::models::nerfw::latent_table::LatentTable;
use crate::models::nerfw::transient_head::TransientHead;

/// Configuration of [`NgpField`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NgpFieldConfig {
    /// The position encoding (`model.ngp.encoding`), flattened: a hash grid is stored as
    /// `"hash": {…}`, as in every checkpoint written before the encoding became a choice.
    #[serde(flatten)]
    pub encoding: SpatialEncodingConfig,
    /// Geometry features passed from the density MLP to the colour MLP (instant-ngp: 15).
    pub geo_features: usize,
    pub density_width: usize,
    /// Hidden layers of the density MLP (instant-ngp: 1).
    pub density_depth: usize,
    pub color_width: usize,
    /// Hidden layers of the colour MLP (instant-ngp: 2).
    pub color_depth: usize,
    pub density_activation: DensityActivation,
    pub seed: u64,
    /// NeRF-W's additions (`wild` in checkpoints written before the rename).
    #[serde(default, alias = "wild")]
    pub nerfw: NerfwFieldConfig,
}

impl Default for NgpFieldConfig {
    fn default() -> Self {
        Self {
            encoding: SpatialEncodingConfig::Hash(HashEncodingConfig::new()),
            geo_features: 15,
            density_width: 64,
            density_depth: 1,
            color_width: 64,
            color_depth: 2,
            density_activation: DensityActivation::TruncExp,
            seed: 0,
            nerfw: NerfwFieldConfig::default(),
        }
    }
}

impl NgpFieldConfig {
    /// Builds the field (every weight drawn on the CPU from `seed`).
    pub fn init(&self, device: &Device) -> NgpField {
        let encoding = self.encoding.init(self.seed.wrapping_add(11), device);
        // One `model.kernels` for the whole field; the encoding's config carries it.
        let kernels = self.encoding.kernels();
        let density_mlp = MlpConfig::new(encoding.output_dim(), 1 + self.geo_features)
            .with_width(self.density_width)
            .with_depth(self.density_depth)
            .with_activation(Activation::Relu)
            .with_output_activation(OutputActivation::None)
            .with_seed(self.seed.wrapping_add(12))
            .with_kernels(kernels)
            .init(device);
        let w = &self.nerfw;
        let color_mlp = MlpConfig::new(1 + self.geo_features + SH_COEFFICIENTS + w.appearance_dim, 3)
            .with_width(self.color_width)
            .with_depth(self.color_depth)
            .with_activation(Activation::Relu)
            .with_output_activation(OutputActivation::Sigmoid)
            .with_seed(self.seed.wrapping_add(13))
            .with_kernels(kernels)
            .init(device);
        let appearance = (w.appearance_dim > 0)
            .then(|| LatentTable::new(w.images, w.appearance_dim, self.seed.wrapping_add(14), device));
        let transient = (w.transient_dim > 0).then(|| {
            let (width, depth) = (w.transient_width.max(1), w.transient_depth);
            TransientHead::new(
                encoding.output_dim(),
                w.images,
                w.transient_dim,
                width,
                depth,
                self.seed.wrapping_add(15),
                device,
            )
        });
        NgpField {
            position_encoding: encoding,
            density_mlp,
            color_mlp,
            appearance,
            transient,
            density_activation: self.density_activation,
        }
    }
}

/// The field: an encoding and two MLPs (and NeRF-W's latents and transient head).
#[derive(Module, Debug)]
pub struct NgpField {
    pub position_encoding: SpatialEncoding,
    pub density_mlp: Mlp,
    pub color_mlp: Mlp,
    /// NeRF-A/W: one appearance latent per training image.
    pub appearance: Option<LatentTable>,
    /// NeRF-W: the transient field.
    pub transient: Option<TransientHead>,
    #[module(skip)]
    density_activation: DensityActivation,
}

impl NgpField {
    /// The device its features are made on.
    pub fn device(&self) -> Device {
        self.position_encoding.device()
    }

    /// Densities and the density MLP's outputs of prepared points
    /// ([`SpatialEncoding::prepare`]).
    ///
    /// # Shapes
    /// - returns `([n], [n, 1 + geo_features])`
    pub fn density(&self, points: &SpatialPoints) -> (Tensor<1>, Tensor<2>) {
        self.density_of(self.position_encoding.forward_points(points))
    }

    /// [`density`](Self::density) from the encoded positions `h` `[n, width]`.
    fn density_of(&self, h: Tensor<2>) -> (Tensor<1>, Tensor<2>) {
        let n = h.dims()[0];
        let out = self.density_mlp.forward(h); // [n, 1 + geo]
        let raw = out.clone().narrow(1, 0, 1).reshape([n]);
        (self.density_activation.apply(raw), out)
    }

    /// The static field with the mean appearance (no transient).
    ///
    /// # Shapes
    /// - `sh`: `[n, 16]` spherical harmonics of the unit view directions
    pub fn forward(&self, points: &SpatialPoints, sh: Tensor<2>) -> FieldOutput {
        self.forward_nerfw(points, sh, &Appearance::Mean, &[]).0
    }

    /// The static field under `appearance`, and the transient field when `appearance` is
    /// per image and the field has a transient head. `images`: the image of each point
    /// (read for the per-image appearances only).
    ///
    /// # Shapes
    /// - `sh`: `[n, 16]`; `images`: `n` indices below the number of training images
    pub fn forward_nerfw(
        &self,
        points: &SpatialPoints,
        sh: Tensor<2>,
        appearance: &Appearance,
        images: &[i32],
    ) -> (FieldOutput, Option<TransientSamples>) {
        let n = points.len();
        let h = self.position_encoding.forward_points(points); // [n, width]
        let (sigma, out) = self.density_of(h.clone()); // [n], [n, 1 + geo]
        let mut color_in = vec![out, sh];
        if let Some(table) = &self.appearance {
            let a = table.dim();
            color_in.push(match appearance {
                Appearance::PerImage | Appearance::PerImageStatic => table.rows(images),
                Appearance::Mean => table.mean().reshape([1, a]).expand([n, a]),
                Appearance::Latent(z) => z.clone().reshape([1, a]).expand([n, a]),
            }); // [n, A]
        }
        let rgb = self.color_mlp.forward(Tensor::cat(color_in, 1)); // [n, 3]
        let transient = match (&self.transient, appearance.transient()) {
            (Some(head), true) => Some(head.forward(h, images)),
            _ => None,
        };
        (FieldOutput { sigma, rgb }, transient)
    }
}
