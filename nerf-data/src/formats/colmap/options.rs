//! `[data.colmap]`: where a COLMAP capture's model and images are, and whether its world is
//! normalised.

use serde::{Deserialize, Serialize};

/// `[data.colmap]`
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ColmapOptions {
    /// The model folder under `data.path`; empty: the first of `sparse/0`, `sparse` and
    /// `data.path` itself that holds `cameras.bin` or `cameras.txt`.
    pub sparse: String,
    /// The image folder under `data.path` (the model's image names are relative to it).
    pub images: String,
    /// Centre, orient (up = +z) and scale the world so the region the cameras frame is
    /// `[−1, 1]³`; `false` keeps COLMAP's coordinates.
    pub normalize: bool,
}

impl Default for ColmapOptions {
    fn default() -> Self {
        Self { sparse: String::new(), images: "images".into(), normalize: true }
    }
}
