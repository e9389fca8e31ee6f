//! `[model.encoding]`: the coordinate MLP's input encoding.

use serde::{Deserialize, Serialize};

/// `[model.encoding] kind`
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum EncodingKind {
    /// Identity: the naive MLP.
    None,
    /// NeRF positional encoding, `L = num_frequencies` octaves of π.
    #[default]
    Frequency,
    /// Gaussian random Fourier features, `num_features` frequencies of scale `scale`.
    Gaussian,
}

/// `[model.encoding]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EncodingSection {
    pub kind: EncodingKind,
    /// Octaves L of the frequency encoding.
    pub num_frequencies: usize,
    /// Prepend the raw input (frequency and gaussian).
    pub include_input: bool,
    /// Random frequencies m of the gaussian encoding (2m features).
    pub num_features: usize,
    /// σ of the gaussian encoding.
    pub scale: f64,
}

impl Default for EncodingSection {
    fn default() -> Self {
        Self { kind: EncodingKind::Frequency, num_frequencies: 8, include_input: true, num_features: 128, scale: 10.0 }
    }
}
