use burn::prelude::*;

use super::{
    FrequencyEncoding, FrequencyEncodingConfig, GaussianEncoding, GaussianEncodingConfig, IdentityEncoding,
    IdentityEncodingConfig, frequency_width, gaussian_width,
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

    /// The output dimension of the encoding it builds (without building it).
    pub fn output_dim(&self) -> usize {
        match self {
            Self::Identity(c) => c.input_dim,
            Self::Frequency(c) => frequency_width(c.input_dim, c.num_frequencies, c.include_input),
            Self::Gaussian(c) => gaussian_width(c.input_dim, c.num_features, c.include_input),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_config_knows_the_output_dimension_of_what_it_builds() {
        let device = Device::flex();
        for include in [true, false] {
            let configs = [
                EncodingConfig::Identity(IdentityEncodingConfig::new(2)),
                EncodingConfig::Frequency(FrequencyEncodingConfig::new(3, 5).with_include_input(include)),
                EncodingConfig::Gaussian(GaussianEncodingConfig::new(2, 7, 3.0).with_include_input(include)),
            ];
            for c in configs {
                assert_eq!(c.output_dim(), c.init(&device).output_dim(), "{c:?}");
            }
        }
    }
}
