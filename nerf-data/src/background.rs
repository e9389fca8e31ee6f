//! `data.background`: the colour behind transparent pixels and empty rays.

use serde::{Deserialize, Serialize};

/// What shows where a ray's opacity is below one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Background {
    /// `(1, 1, 1)`: the NeRF-synthetic benchmark's convention.
    White,
    Black,
    /// A fixed colour in `[0, 1]³`.
    Color([f32; 3]),
    /// Uniform random colour per ray in training (forces the field to model opacity);
    /// white at evaluation.
    Random,
}

impl Background {
    /// The colour targets are composited on (random backgrounds are white at evaluation;
    /// training draws its own per ray).
    pub fn color(self) -> [f32; 3] {
        match self {
            Self::White | Self::Random => [1.0; 3],
            Self::Black => [0.0; 3],
            Self::Color(c) => c,
        }
    }
}
