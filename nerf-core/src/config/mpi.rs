//! `[model.mpi]`: the multiplane image and the stereo network.

use serde::{Deserialize, Serialize};

use crate::config::auto::Auto;
use crate::models::mpi::compositor::Compositing;

/// `[model.mpi]`: the multiplane image (used with `model.kind = "mpi"`; see
/// `nerf-core/src/models/mpi/geometry.rs` for the conventions). `"auto"` values follow from the
/// training cameras and the scene's depth bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpiSection {
    /// Planes D (the paper: 32).
    pub planes: usize,
    /// Texture size in texels; auto = the reference image grown by `padding` on each side.
    pub width: Auto<usize>,
    pub height: Auto<usize>,
    /// Extra texture on each side, as a fraction of the reference image (views beside the
    /// reference camera look past its border).
    pub padding: f32,
    /// Depths of the nearest and farthest plane (world units, before NDC); auto = the scene's
    /// depth bounds (LLFF: 0.9 × the nearest bound, the farthest bound).
    pub near: Auto<f32>,
    pub far: Auto<f32>,
    /// `"over"` (back-to-front over operator, the paper's) or `"volume"` (the same planes as
    /// densities through the volume renderer; equal up to rounding).
    pub compositing: Compositing,
    /// The farthest plane is opaque.
    pub opaque_back: bool,
    /// Weight of the total-variation term on the texels read (0 = off).
    pub tv_weight: f32,
    /// `nerf-cli stereo`: channels of the UNet's first level.
    pub net_width: usize,
    /// `nerf-cli stereo`: triplets are drawn among this many training cameras nearest to the
    /// reference.
    pub net_neighbours: usize,
}

impl Default for MpiSection {
    fn default() -> Self {
        Self {
            planes: 32,
            width: Auto::Auto,
            height: Auto::Auto,
            padding: 0.1,
            near: Auto::Auto,
            far: Auto::Auto,
            compositing: Compositing::Over,
            opaque_back: true,
            tv_weight: 0.0,
            net_width: 16,
            net_neighbours: 4,
        }
    }
}
