//! `data.kind`: which loader reads `data.path`. One enum for the config and the loaders.

use serde::{Deserialize, Serialize};

/// The kinds of data a run can fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DataKind {
    /// A 2D image (PNG/JPEG at `path`, or the embedded procedural image).
    #[default]
    Image,
    /// The NeRF-synthetic layout: `transforms_{train,val,test}.json` and RGBA images.
    Blender,
    /// instant-ngp's `transforms.json` (one file, intrinsics and lens distortion per scene or frame).
    InstantNgp,
    /// LLFF: `poses_bounds.npy` and `images_N/`.
    Llff,
    /// A COLMAP sparse model (binary or text) and its image folder.
    Colmap,
    /// The embedded scene of three spheres (no files).
    Procedural,
}

crate::display_as_config_name!(DataKind);

impl DataKind {
    /// Whether this kind is a posed scene (everything but a 2D image).
    pub fn is_scene(self) -> bool {
        self != Self::Image
    }
}
