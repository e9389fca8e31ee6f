//! A coordinate MLP: `f(x) = MLP(γ(x))`, the lecture's "store an image in a network" model.

use burn::prelude::*;

use crate::config::{EncodingKind, RunConfig};
use crate::encoding::{
    Encoding, EncodingConfig, FrequencyEncodingConfig, GaussianEncodingConfig, IdentityEncodingConfig,
};
use crate::field::mlp::{Mlp, MlpConfig};

/// Configuration of [`CoordinateField`].
#[derive(Debug, Clone)]
pub struct CoordinateFieldConfig {
    pub encoding: EncodingConfig,
    pub mlp: MlpConfig,
}

impl CoordinateFieldConfig {
    /// The field a run config describes, for `input_dim` coordinates and `output_dim` values.
    /// The encoding and the weights are seeded from `config.seed` (on the CPU, so every backend
    /// starts from the same numbers).
    pub fn from_run(config: &RunConfig, input_dim: usize, output_dim: usize) -> Self {
        let m = &config.model;
        let e = &m.encoding;
        let encoding = match e.kind {
            EncodingKind::None => EncodingConfig::Identity(IdentityEncodingConfig::new(input_dim)),
            EncodingKind::Frequency => EncodingConfig::Frequency(
                FrequencyEncodingConfig::new(input_dim, e.num_frequencies).with_include_input(e.include_input),
            ),
            EncodingKind::Gaussian => EncodingConfig::Gaussian(
                GaussianEncodingConfig::new(input_dim, e.num_features, e.scale)
                    .with_seed(config.seed)
                    .with_include_input(e.include_input),
            ),
        };
        let encoded_dim = encoding.output_dim();
        let mlp = MlpConfig::new(encoded_dim, output_dim)
            .with_width(m.width)
            .with_depth(m.depth)
            .with_activation(m.activation)
            .with_output_activation(m.output_activation)
            .with_seed(config.seed);
        Self { encoding, mlp }
    }

    /// Builds the field on `device`.
    pub fn init(&self, device: &Device) -> CoordinateField {
        CoordinateField { encoding: self.encoding.init(device), mlp: self.mlp.init(device) }
    }
}

/// `x → γ(x) → MLP`.
#[derive(Module, Debug)]
pub struct CoordinateField {
    pub encoding: Encoding,
    pub mlp: Mlp,
}

impl CoordinateField {
    /// # Shapes
    /// - `x`: `[n, input_dim]` → `[n, output_dim]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.mlp.forward(self.encoding.forward(x))
    }
}
