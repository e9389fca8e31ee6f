//! `[data]`: which data a run fits and how its loader reads it. The config schema embeds this
//! table as it is, and every loader takes it, so each option is defined once.

use serde::{Deserialize, Serialize};

use crate::background::Background;
use crate::data_kind::DataKind;
use crate::formats::colmap::options::ColmapOptions;
use crate::pose_noise::PoseNoise;
use crate::wild::WildOptions;

/// `[data]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataSection {
    pub kind: DataKind,
    /// File or folder; empty selects the embedded default. Relative paths are taken from the
    /// working directory.
    pub path: String,
    /// Side in pixels of the embedded procedural image or scene (used when `path` is empty).
    pub image_size: usize,
    /// Which pixels an image fit trains on; the rest are held out for validation.
    pub holdout: Holdout,
    /// Colour composited behind transparent pixels and rendered where rays end empty.
    pub background: Background,
    /// Integer downscale of scene images on load (area filter); 1 = full size.
    pub downscale: usize,
    /// Skip frames whose image file is missing (with a warning) instead of failing.
    pub skip_missing: bool,
    /// instant-ngp, LLFF and COLMAP (images sorted by name): frame `i` is held out (val/test)
    /// when `i % holdout_every == 0`.
    pub holdout_every: usize,
    /// LLFF: when > 0, the N cameras farthest from the mean camera centre are held out
    /// instead (views outside the training baseline: extrapolation).
    pub holdout_outer: usize,
    /// LLFF: read `images_<llff_factor>` (1 reads `images`).
    pub llff_factor: usize,
    /// LLFF: normalised device coordinates (forward-facing scenes).
    pub ndc: bool,
    /// Procedural scene: training views (val/test get `val_views`).
    pub views: usize,
    pub val_views: usize,
    /// Procedural scene: put it under a far, opaque, textured sky (a sphere of radius 25 about
    /// the spheres' `[−1, 1]³`): the unbounded variant, for models that reach past their box.
    pub sky: bool,
    /// `[data.wild]`: a seeded "wild" transform of the training images (NeRF in the Wild
    /// experiments).
    pub wild: WildOptions,
    /// `[data.colmap]`: the model and image folders of a COLMAP capture, and normalisation.
    pub colmap: ColmapOptions,
    /// `[data.pose_noise]`: seeded errors added to the training poses (pose refinement
    /// experiments).
    pub pose_noise: PoseNoise,
}

impl Default for DataSection {
    fn default() -> Self {
        Self {
            kind: DataKind::Image,
            path: String::new(),
            image_size: 64,
            holdout: Holdout::None,
            background: Background::White,
            downscale: 1,
            skip_missing: false,
            holdout_every: 8,
            holdout_outer: 0,
            llff_factor: 8,
            ndc: true,
            views: 24,
            val_views: 8,
            sky: false,
            wild: WildOptions::default(),
            colmap: ColmapOptions::default(),
            pose_noise: PoseNoise::default(),
        }
    }
}

impl DataSection {
    /// The colour transparent pixels are composited on.
    pub fn background_color(&self) -> [f32; 3] {
        self.background.color()
    }
}

/// `[data] holdout`: the train/validation split of an image's pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Holdout {
    /// Train on every pixel and validate on every pixel (memorisation).
    #[default]
    None,
    /// Train on pixels with even row and even column (¼ of them, Tancik et al.'s protocol);
    /// validate on the other ¾ (generalisation between the training pixels).
    Grid,
}

impl Holdout {
    /// Whether pixel `(row, col)` is a training pixel.
    pub fn is_train(self, row: usize, col: usize) -> bool {
        match self {
            Self::None => true,
            Self::Grid => row.is_multiple_of(2) && col.is_multiple_of(2),
        }
    }
}
