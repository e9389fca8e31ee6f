//! `[model.ngp]`: the instant-ngp model.

use serde::{Deserialize, Serialize};

use crate::kernels::Kernels;

use crate::config::auto::Auto;
use crate::field::activation::DensityActivation;

/// `[model.ngp]`: the instant-ngp model (used with `model.kind = "ngp"`). `"auto"` values follow
/// from the scene box and the training images' resolution (see `NgpModelConfig::from_run`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NgpSection {
    /// The field's position encoding: `"hash"` (instant-ngp's grid, the keys below up to
    /// `finest_resolution`) or `"frequency"` (NeRF's γ of the box-normalised position with
    /// `frequencies` octaves: the same sampler and MLPs, the ablation of the grid).
    pub encoding: NgpEncoding,
    /// Octaves of `encoding = "frequency"` (NeRF: 10).
    pub frequencies: usize,
    /// Hash levels L.
    pub levels: Auto<usize>,
    /// Features per level F.
    pub features_per_level: usize,
    /// log2 of the largest per-level table; auto = enough for the finest level, at most
    /// `max_log2_table`.
    pub log2_table: Auto<u32>,
    pub max_log2_table: u32,
    /// Coarsest grid resolution N_min.
    pub base_resolution: usize,
    /// Finest grid resolution N_max.
    pub finest_resolution: Auto<usize>,
    pub geo_features: usize,
    pub density_width: usize,
    pub density_depth: usize,
    pub color_width: usize,
    pub color_depth: usize,
    pub density_activation: DensityActivation,
    /// The box the encoding and the occupancy grid cover: `[]` = the scene's box, or
    /// `[xmin, ymin, zmin, xmax, ymax, zmax]`.
    pub aabb: Vec<f32>,
    /// Occupancy grid cells per axis.
    pub grid_resolution: Auto<usize>,
    /// Optical thickness per marching step above which a cell is occupied (instant-ngp: 0.01).
    pub grid_threshold: f32,
    pub grid_decay: f32,
    /// Steps between occupancy grid updates.
    pub grid_update_every: usize,
    /// Updates that evaluate every cell before switching to occupied + random cells.
    pub grid_warmup: usize,
    /// Fraction of the other cells evaluated per update after the warm-up.
    pub grid_fraction: f64,
    /// At most this many of the other cells evaluated per update (0: no cap), so that an
    /// update's cost does not grow with the grid (`OccupancyGrid::capped_fraction`).
    pub grid_max_random: usize,
    /// Marching step in world units; auto = half an occupancy cell.
    pub step: Auto<f32>,
    pub max_samples: usize,
    /// Early ray termination: samples after the transmittance falls below this are dropped
    /// (0 = off).
    pub early_stop: f32,
    /// Samples per training batch: rays are added (up to `train.batch_size`) until it is
    /// reached. 0 = always `train.batch_size` rays.
    pub sample_budget: usize,
    /// Unbounded scenes: `"mipnerf360"` contracts the world beyond the inner half of `aabb`
    /// into its outer half (`models/ngp/contraction.rs`); `"none"` keeps to the box.
    pub contraction: Contraction,
    /// Occupancy cells no training camera sees are never occupied (instant-ngp, nerfacc).
    pub cull_unseen: bool,
    /// Adam leaves the values whose gradient is exactly 0 (hash rows no sample touched) as they
    /// are, moments included (`kernels/adam.rs`; tiny-cuda-nn's rule). Needs fused kernels.
    pub lazy_adam: bool,
    /// Unbounded scenes: instant-ngp's cone stepping, a world step of at least
    /// `cone_angle · distance` (instant-ngp on real scenes: 1/256); 0 = the contracted step.
    pub cone_angle: f32,
    /// Weight of mip-NeRF 360's distortion loss on the training rays' weights
    /// (`render/distortion.rs`; nerfacto: 0.002); 0 = off. Marches on the host.
    pub distortion: f32,
    /// The old spelling of `model.kernels`, read for this release only: the loader moves it to
    /// `model.kernels` before the config is built, so it is always `None` here and never written.
    #[serde(default, skip_serializing, rename = "kernels")]
    pub old_kernels: Option<Kernels>,
    /// Where rays are marched: `"auto"` (on the device for the `Cube` backends, wgpu and
    /// CUDA, on the host for the CPU ones), `"host"` (`models/ngp/ray_marcher.rs`) or
    /// `"device"` (the backend-extension marcher of `kernels/ray_march.rs` on any backend).
    /// The device marcher needs `kernels = "fused"`, a bounded scene and no transient field;
    /// `"auto"` marches on the host where those do not hold.
    pub marcher: Marcher,
}

/// `model.ngp.encoding`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum NgpEncoding {
    /// The multiresolution hash grid.
    #[default]
    Hash,
    /// NeRF's positional encoding of the box-normalised position.
    Frequency,
}

/// `model.ngp.marcher`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Marcher {
    /// The device marcher on the `Cube` backends, the host marcher on the CPU ones.
    #[default]
    Auto,
    /// The host marcher: positions computed on the CPU and uploaded.
    Host,
    /// The device marcher (count and fill passes): positions made where the field reads them.
    Device,
}

impl std::fmt::Display for Marcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Auto => "auto",
            Self::Host => "host",
            Self::Device => "device",
        })
    }
}

/// `model.ngp.contraction`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Contraction {
    /// Rays are clipped to the box (bounded scenes).
    #[default]
    None,
    /// mip-NeRF 360's contraction (L∞ form): the inner half of the box is the world as it is,
    /// everything beyond it is mapped into the outer half.
    Mipnerf360,
}

impl Default for NgpSection {
    fn default() -> Self {
        Self {
            encoding: NgpEncoding::Hash,
            frequencies: 10,
            levels: Auto::Auto,
            features_per_level: 2,
            log2_table: Auto::Auto,
            max_log2_table: 19,
            base_resolution: 16,
            finest_resolution: Auto::Auto,
            geo_features: 15,
            density_width: 64,
            density_depth: 1,
            color_width: 64,
            color_depth: 2,
            density_activation: DensityActivation::TruncExp,
            aabb: Vec::new(),
            grid_resolution: Auto::Auto,
            grid_threshold: 0.01,
            grid_decay: 0.6,
            grid_update_every: 8,
            grid_warmup: 4,
            grid_fraction: 0.25,
            grid_max_random: 65536,
            step: Auto::Auto,
            max_samples: 1024,
            early_stop: 1e-4,
            sample_budget: 65536,
            contraction: Contraction::None,
            distortion: 0.0,
            cone_angle: 0.0,
            cull_unseen: true,
            lazy_adam: false,
            old_kernels: None,
            marcher: Marcher::Auto,
        }
    }
}
