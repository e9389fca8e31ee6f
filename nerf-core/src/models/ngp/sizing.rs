//! The ngp model's `"auto"` sizes, from the scene.
//!
//! Model sizes follow the scene when the config says `"auto"` ([`NgpModelConfig::from_run`]):
//! the box's footprint in the training images, in pixels (`P`), sets the finest hash
//! resolution `N_max = 2P` rounded up to a power of two (two grid cells per pixel, the
//! instant-ngp ratio at 800² on the synthetic scenes), the levels grow by about 1.5× from
//! `N_min` (`L = 1 + ⌈log_{1.5}(N_max/N_min)⌉`, at most 16), the table is just large enough for
//! the finest level to be dense (at most `2^max_log2_table`), the occupancy grid has about one
//! cell per 2 pixels (`P/2` rounded to a power of two, in 16..=128), and the marching step is
//! half a grid cell.

use nerf_data::{Aabb, SceneSplit};
use serde::{Deserialize, Serialize};

use crate::config::RunConfig;
use crate::config::ngp::NgpEncoding;
use crate::encoding::{BoxFrequencyConfig, HashEncodingConfig, SpatialEncodingConfig};
use crate::models::nerfw::field_config::NerfwFieldConfig;
use crate::models::ngp::field::NgpFieldConfig;
use crate::models::ngp::model::NgpModelConfig;

/// What the `"auto"` sizing saw and chose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NgpSizing {
    /// Median footprint of the scene box in the training images, in pixels.
    pub box_pixels: f32,
    pub levels: usize,
    pub log2_table: u32,
    pub finest_resolution: usize,
    pub grid_resolution: usize,
    pub step: f32,
}

fn next_pow2(v: f32) -> usize {
    (v.max(1.0).ceil() as usize).next_power_of_two()
}

/// Median over (up to 25) training frames of the scene box's projected extent in pixels,
/// clipped to the image; the image size for NDC scenes, where the box fills every view.
pub fn box_pixels(train: &SceneSplit, aabb: &Aabb) -> f32 {
    let Some(first) = train.frames.first() else { return 64.0 };
    let full = first.image.width.max(first.image.height) as f32;
    if train.ndc.is_some() {
        return full;
    }
    let stride = train.frames.len().div_ceil(25).max(1);
    let mut extents: Vec<f32> = train
        .frames
        .iter()
        .step_by(stride)
        .map(|f| {
            let (w, h) = (f.image.width as f32, f.image.height as f32);
            let (mut u0, mut u1, mut v0, mut v1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
            for c in 0..8 {
                let p = [0, 1, 2].map(|a| if c >> a & 1 == 1 { aabb.max[a] } else { aabb.min[a] });
                match f.camera.project(p) {
                    Some((u, v, _)) => {
                        (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
                    }
                    None => return w.max(h), // the camera is inside or beside the box
                }
            }
            (u1.min(w) - u0.max(0.0)).max(v1.min(h) - v0.max(0.0)).max(1.0)
        })
        .collect();
    extents.sort_by(f32::total_cmp);
    extents[extents.len() / 2]
}

impl NgpModelConfig {
    /// The model `[model.ngp]` describes for the scene `train`, with `"auto"` resolved.
    pub fn from_run(config: &RunConfig, train: &SceneSplit) -> Self {
        let n = &config.model.ngp;
        let aabb = if n.aabb.len() == 6 {
            Aabb { min: [n.aabb[0], n.aabb[1], n.aabb[2]], max: [n.aabb[3], n.aabb[4], n.aabb[5]] }
        } else {
            train.scene_box
        };
        let pixels = box_pixels(train, &aabb);
        let finest = n.finest_resolution.or_else(|| next_pow2(2.0 * pixels).clamp(32, 4096));
        let base = n.base_resolution.clamp(1, finest);
        let levels = n.levels.or_else(|| {
            let ratio = finest as f64 / base as f64;
            (1 + (ratio.ln() / 1.5f64.ln()).ceil().max(0.0) as usize).min(16)
        });
        let log2_table = n.log2_table.or_else(|| {
            let vertices = ((finest + 1) as f64).powi(3);
            (vertices.log2().ceil() as u32).clamp(10, n.max_log2_table.max(10))
        });
        let grid = n.grid_resolution.or_else(|| next_pow2(pixels / 2.0).clamp(16, 128));
        let extent = (0..3).map(|a| aabb.max[a] - aabb.min[a]).fold(0.0f32, f32::max);
        let step = n.step.or_else(|| 0.5 * extent / grid as f32);
        let encoding = match n.encoding {
            NgpEncoding::Hash => SpatialEncodingConfig::Hash(
                HashEncodingConfig::new()
                    .with_levels(levels)
                    .with_features(n.features_per_level)
                    .with_log2_table(log2_table)
                    .with_base_resolution(base)
                    .with_finest_resolution(finest)
                    .with_aabb_min(aabb.min)
                    .with_aabb_max(aabb.max)
                    .with_kernels(config.model.kernels),
            ),
            NgpEncoding::Frequency => SpatialEncodingConfig::Frequency(BoxFrequencyConfig {
                frequencies: n.frequencies,
                aabb_min: aabb.min,
                aabb_max: aabb.max,
                kernels: config.model.kernels,
            }),
        };
        let field = NgpFieldConfig {
            encoding,
            geo_features: n.geo_features,
            density_width: n.density_width,
            density_depth: n.density_depth,
            color_width: n.color_width,
            color_depth: n.color_depth,
            density_activation: n.density_activation,
            seed: config.seed,
            nerfw: {
                let w = &config.model.nerfw;
                NerfwFieldConfig {
                    images: if w.appearance_dim > 0 || w.transient_dim > 0 { train.frames.len() } else { 0 },
                    appearance_dim: w.appearance_dim,
                    transient_dim: w.transient_dim,
                    transient_width: w.transient_width,
                    transient_depth: w.transient_depth,
                    beta_min: w.beta_min,
                    transient_density_weight: w.transient_density_weight,
                }
            },
        };

        Self {
            field,
            aabb_min: aabb.min,
            aabb_max: aabb.max,
            grid_resolution: grid,
            grid_density_threshold: n.grid_threshold / step,
            grid_decay: n.grid_decay,
            step,
            max_samples: n.max_samples,
            early_stop: n.early_stop,
            contraction: n.contraction,
            marcher: n.marcher,
            distortion: n.distortion,
            cone_angle: n.cone_angle,
            sizing: Some(NgpSizing {
                box_pixels: pixels,
                levels,
                log2_table,
                finest_resolution: finest,
                grid_resolution: grid,
                step,
            }),
            pose_images: config.train.pose.enabled.then_some(train.frames.len()),
        }
    }
}
