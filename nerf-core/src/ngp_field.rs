//! The instant-ngp field: a hash-encoded position feeds a tiny density MLP; its outputs (the
//! first is the raw log-density) plus the spherical-harmonics encoding of the view direction
//! feed a tiny colour MLP.
//!
//! `h(x) → MLP(density_width × density_depth) → [σ_raw, g₁…g_G]`, `σ = act(σ_raw)`;
//! `[σ_raw, g, SH₁₆(d)] → MLP(color_width × color_depth) → sigmoid → rgb`.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::encoding::{HashEncoding, HashEncodingConfig, HashLookup, SH_COEFFICIENTS};
use crate::{Activation, DensityActivation, FieldOutput, Mlp, MlpConfig, OutputActivation};

/// Configuration of [`NgpField`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NgpFieldConfig {
    pub hash: HashEncodingConfig,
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
}

impl Default for NgpFieldConfig {
    fn default() -> Self {
        Self {
            hash: HashEncodingConfig::new(),
            geo_features: 15,
            density_width: 64,
            density_depth: 1,
            color_width: 64,
            color_depth: 2,
            density_activation: DensityActivation::TruncExp,
            seed: 0,
        }
    }
}

impl NgpFieldConfig {
    /// Builds the field (every weight drawn on the CPU from `seed`).
    pub fn init(&self, device: &Device) -> NgpField {
        let hash = self.hash.clone().with_seed(self.seed.wrapping_add(11)).init(device);
        let density_mlp = MlpConfig::new(hash.output_dim(), 1 + self.geo_features)
            .with_width(self.density_width)
            .with_depth(self.density_depth)
            .with_activation(Activation::Relu)
            .with_output_activation(OutputActivation::None)
            .with_seed(self.seed.wrapping_add(12))
            .init(device);
        let color_mlp = MlpConfig::new(1 + self.geo_features + SH_COEFFICIENTS, 3)
            .with_width(self.color_width)
            .with_depth(self.color_depth)
            .with_activation(Activation::Relu)
            .with_output_activation(OutputActivation::Sigmoid)
            .with_seed(self.seed.wrapping_add(13))
            .init(device);
        NgpField { position_encoding: hash, density_mlp, color_mlp, density_activation: self.density_activation }
    }
}

/// The hash-grid field.
#[derive(Module, Debug)]
pub struct NgpField {
    pub position_encoding: HashEncoding,
    pub density_mlp: Mlp,
    pub color_mlp: Mlp,
    #[module(skip)]
    density_activation: DensityActivation,
}

impl NgpField {
    /// Densities and the density MLP's outputs of looked-up points.
    ///
    /// # Shapes
    /// - returns `([n], [n, 1 + geo_features])`
    pub fn density(&self, lookup: &HashLookup) -> (Tensor<1>, Tensor<2>) {
        let n = lookup.points;
        let h = self.position_encoding.forward_lookup(lookup); // [n, L·F]
        let out = self.density_mlp.forward(h); // [n, 1 + geo]
        let raw = out.clone().narrow(1, 0, 1).reshape([n]);
        (self.density_activation.apply(raw), out)
    }

    /// # Shapes
    /// - `sh`: `[n, 16]` spherical harmonics of the unit view directions
    pub fn forward(&self, lookup: &HashLookup, sh: Tensor<2>) -> FieldOutput {
        let (sigma, geo) = self.density(lookup);
        let rgb = self.color_mlp.forward(Tensor::cat(vec![geo, sh], 1)); // [n, 3]
        FieldOutput { sigma, rgb }
    }
}
