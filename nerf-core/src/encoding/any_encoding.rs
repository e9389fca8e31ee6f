use burn::prelude::*;

use super::{
    FrequencyEncoding, FrequencyEncodingConfig, GaussianEncoding, GaussianEncodingConfig,
    IdentityEncoding, IdentityEncodingConfig,
};

/// Any of the encodings, chosen by the config at runtime.
#[derive(Debug, Clone)]
pub enum EncodingConfig {
    Identity(IdentityEncodingConfig),
    Frequency(FrequencyEncodingConfig),
    Gaussian(GaussianEncodingConfig),
}

impl EncodingConfig {
    /// Builds the chosen encoding.
    pub fn init(&self, device: &Device) -> Encoding {
        match self {
            Self::Identity(c) => Encoding::Identity(c.init(device)),
            Self::Frequency(c) => Encoding::Frequency(c.init(device)),
            Self::Gaussian(c) => Encoding::Gaussian(c.init(device)),
        }
    }
}

/// An encoding module of any kind.
#[derive(Module, Debug)]
pub enum Encoding {
    Identity(IdentityEncoding),
    Frequency(FrequencyEncoding),
    Gaussian(GaussianEncoding),
}

impl Encoding {
    /// Output dimension.
    pub fn output_dim(&self) -> usize {
        match self {
            Self::Identity(e) => e.output_dim(),
            Self::Frequency(e) => e.output_dim(),
            Self::Gaussian(e) => e.output_dim(),
        }
    }

    /// # Shapes
    /// - `x`: `[n, d]` → `[n, output_dim]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        match self {
            Self::Identity(e) => e.forward(x),
            Self::Frequency(e) => e.forward(x),
            Self::Gaussian(e) => e.forward(x),
        }
    }
}
