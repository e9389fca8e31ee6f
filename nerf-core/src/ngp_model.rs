//! The instant-ngp model (Müller et al. 2022): march each ray through the occupancy grid,
//! drop samples behind opaque surfaces (early termination, from a gradient-free density
//! pass), evaluate the hash-grid field on the samples that are left, composite them.
//!
//! Model sizes follow the scene when the config says `"auto"` ([`NgpModelConfig::from_run`]):
//! the box's footprint in the training images, in pixels (`P`), sets the finest hash
//! resolution `N_max = 2P` rounded up to a power of two (two grid cells per pixel, the
//! instant-ngp ratio at 800² on the synthetic scenes), the levels grow by about 1.5× from
//! `N_min` (`L = 1 + ⌈log_{1.5}(N_max/N_min)⌉`, at most 16), the table is just large enough for
//! the finest level to be dense (at most `2^max_log2_table`), the occupancy grid has about one
//! cell per 2 pixels (`P/2` rounded to a power of two, in 16..=128), and the marching step is
//! half a grid cell.

use burn::prelude::*;
use nerf_data::{Aabb, RayBatchCpu, SceneSplit};
use serde::{Deserialize, Serialize};

use crate::config::RunConfig;
use crate::encoding::{HashEncodingConfig, spherical_harmonics_rows};
use crate::ray_marcher::{MarchOptions, PackedSamples, march, transmittance_mask};
use crate::renderer::{RenderOutput, render_packed, render_packed_wild};
use crate::{Appearance, NgpField, NgpFieldConfig, OccupancyGrid, Rng, WildFieldConfig};

/// Configuration of [`NgpModel`], every `"auto"` resolved (checkpoints store it as JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NgpModelConfig {
    pub field: NgpFieldConfig,
    pub aabb_min: [f32; 3],
    pub aabb_max: [f32; 3],
    pub grid_resolution: usize,
    /// Occupancy threshold as a density (`grid_threshold / step`).
    pub grid_density_threshold: f32,
    pub grid_decay: f32,
    pub step: f32,
    pub max_samples: usize,
    pub early_stop: f32,
}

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
    pub fn from_run(config: &RunConfig, train: &SceneSplit) -> (Self, NgpSizing) {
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
        let hash = HashEncodingConfig::new()
            .with_levels(levels)
            .with_features(n.features_per_level)
            .with_log2_table(log2_table)
            .with_base_resolution(base)
            .with_finest_resolution(finest)
            .with_aabb_min(aabb.min)
            .with_aabb_max(aabb.max);
        let field = NgpFieldConfig {
            hash,
            geo_features: n.geo_features,
            density_width: n.density_width,
            density_depth: n.density_depth,
            color_width: n.color_width,
            color_depth: n.color_depth,
            density_activation: n.density_activation,
            seed: config.seed,
            wild: {
                let w = &config.model.wild;
                WildFieldConfig {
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
        let model = Self {
            field,
            aabb_min: aabb.min,
            aabb_max: aabb.max,
            grid_resolution: grid,
            grid_density_threshold: n.grid_threshold / step,
            grid_decay: n.grid_decay,
            step,
            max_samples: n.max_samples,
            early_stop: n.early_stop,
        };
        (model, NgpSizing { box_pixels: pixels, levels, log2_table, finest_resolution: finest, grid_resolution: grid, step })
    }

    /// Builds the model with every grid cell occupied.
    pub fn init(&self, device: &Device) -> NgpModel {
        let aabb = Aabb { min: self.aabb_min, max: self.aabb_max };
        NgpModel {
            field: self.field.init(device),
            grid: OccupancyGrid::new(self.grid_resolution, aabb, self.grid_density_threshold, self.grid_decay),
            config: self.clone(),
        }
    }
}

/// Typed output of [`NgpModel::forward`].
#[derive(Debug, Clone)]
pub struct NgpOutput {
    pub render: RenderOutput,
    /// Rays rendered (the first `rays` of the batch: the sample budget may stop early).
    pub rays: usize,
    /// Samples the marcher kept (after empty-space skipping).
    pub marched: usize,
    /// Samples the field was evaluated on with gradients (after early termination).
    pub samples: usize,
    /// NeRF-W's transient parts, when the field has a transient head and the render is
    /// [`Appearance::PerImage`] (then `render` is the static + transient composite).
    pub transient: Option<TransientRender>,
}

/// The transient side of a NeRF-W render.
#[derive(Debug, Clone)]
pub struct TransientRender {
    /// `[rays]` rendered uncertainty β̂ (β_min included).
    pub beta: Tensor<1>,
    /// `[samples]` transient densities (their mean is regularised).
    pub sigma: Tensor<1>,
    /// Each field alone (renders only: `forward` without `rng`).
    pub static_only: Option<RenderOutput>,
    pub transient_only: Option<RenderOutput>,
    /// λ_u of the config.
    pub density_weight: f32,
}

/// How much of the grid and the hash table the scene uses (reported at the end of a fit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NgpUsage {
    pub grid_cells: usize,
    pub occupied_cells: usize,
    /// Rows per level.
    pub table_rows: Vec<usize>,
    /// Rows per level touched by points in occupied cells.
    pub used_rows: Vec<usize>,
}

/// The instant-ngp model: the hash-grid field and its occupancy grid.
#[derive(Module, Debug)]
pub struct NgpModel {
    pub field: NgpField,
    /// Updated by the trainer ([`update_occupancy`](Self::update_occupancy)), saved with
    /// checkpoints; not a parameter.
    #[module(skip)]
    pub grid: OccupancyGrid,
    /// The (resolved) configuration it was built from; checkpoints store it.
    #[module(skip)]
    pub config: NgpModelConfig,
}

/// Points per density pass (bounds memory).
const DENSITY_CHUNK: usize = 1 << 16;

impl NgpModel {
    /// Densities at `points` `[n · 3]`, without gradients, in chunks.
    pub fn density_at(&self, points: &[f32]) -> Vec<f32> {
        let field = self.field.valid();
        let mut out = Vec::with_capacity(points.len() / 3);
        for chunk in points.chunks(DENSITY_CHUNK * 3) {
            let lookup = field.position_encoding.lookup(chunk);
            let (sigma, _) = field.density(&lookup);
            out.extend(sigma.into_data().convert::<f32>().iter::<f32>());
        }
        out
    }

    /// One occupancy grid update (see `OccupancyGrid::query`).
    pub fn update_occupancy(&mut self, rng: &mut Rng, warmup: usize, fraction: f64) {
        let query = self.grid.query(rng, warmup, fraction);
        let sigma = self.density_at(&query.points);
        self.grid.apply(&query, &sigma);
    }

    /// Marches the rays; `rng = Some` jitters the first step (training).
    pub fn march(&self, rays: &RayBatchCpu, sample_budget: usize, rng: Option<&mut Rng>) -> PackedSamples {
        let options = MarchOptions { step: self.config.step, max_samples: self.config.max_samples, sample_budget };
        march(rays, &self.grid.aabb, Some(&self.grid), options, rng)
    }

    /// Renders a batch (see the module doc). `sample_budget` caps the samples per batch by
    /// rendering only the first rays (0 = all rays); `early_stop` runs the gradient-free
    /// density pass for early ray termination (when the config's `early_stop > 0`; it sees the
    /// static density only). `appearance` picks the NeRF-W latents ([`Appearance::PerImage`]
    /// reads `rays.image`, which must index training images). Without `rng` (a render, not a
    /// training step) a NeRF-W render also composites each field alone.
    pub fn forward(&self, rays: &RayBatchCpu, sample_budget: usize, early_stop: bool, rng: Option<&mut Rng>, appearance: &Appearance) -> NgpOutput {
        let device = self.field.position_encoding.table.device();
        let rendering = rng.is_none();
        let marched = self.march(rays, sample_budget, rng);
        let n_rays = marched.rays();
        let marched_count = marched.len();
        let packed = if early_stop && self.config.early_stop > 0.0 && !marched.is_empty() {
            // Gradient-free and chunked, so memory stays bounded however many samples survive
            // the grid (early in training almost all of them).
            let sigma = self.density_at(&marched.positions);
            let keep = transmittance_mask(&marched, &sigma, self.config.early_stop);
            marched.filter(&keep)
        } else {
            marched
        };
        let lookup = self.field.position_encoding.lookup(&packed.positions);
        let background = Tensor::<2>::from_data(TensorData::new(rays.background[..n_rays * 3].to_vec(), [n_rays, 3]), &device);
        if packed.is_empty() {
            let render = render_packed(Tensor::zeros([1], &device), Tensor::zeros([1, 3], &device), &packed.ray_start, &packed.t, &packed.delta, background);
            return NgpOutput { render, rays: n_rays, marched: marched_count, samples: 0, transient: None };
        }
        let dirs: Vec<f32> = packed.ray.iter().flat_map(|r| rays.directions[r * 3..r * 3 + 3].iter().copied()).collect();
        let sh = Tensor::<2>::from_data(TensorData::new(spherical_harmonics_rows(&dirs), [packed.len(), 16]), &device);
        let images: Vec<i32> = match appearance {
            Appearance::PerImage | Appearance::PerImageStatic => packed.ray.iter().map(|r| rays.image[*r] as i32).collect(),
            _ => Vec::new(),
        };
        let (out, transient) = self.field.forward_wild(&lookup, sh, appearance, &images);
        match transient {
            None => {
                let render = render_packed(out.sigma, out.rgb, &packed.ray_start, &packed.t, &packed.delta, background);
                NgpOutput { render, rays: n_rays, marched: marched_count, samples: packed.len(), transient: None }
            }
            Some(tr) => {
                let w = &self.config.field.wild;
                let r = render_packed_wild(out.sigma, out.rgb, &tr, w.beta_min, rendering, &packed.ray_start, &packed.t, &packed.delta, background);
                let transient = TransientRender {
                    beta: r.beta,
                    sigma: tr.sigma,
                    static_only: r.static_only,
                    transient_only: r.transient_only,
                    density_weight: w.transient_density_weight,
                };
                NgpOutput { render: r.full, rays: n_rays, marched: marched_count, samples: packed.len(), transient: Some(transient) }
            }
        }
    }

    /// Grid cells and table rows the scene uses: rows touched by a lattice of points (spaced
    /// like the finest level, at most 4³ per cell) in every occupied cell.
    pub fn usage(&self) -> NgpUsage {
        let enc = &self.field.position_encoding;
        let layout = enc.level_layout();
        let finest = layout.last().map_or(1, |l| l.resolution);
        let sub = (finest / self.grid.resolution).clamp(1, 4);
        let size = self.grid.cell_size();
        let total: usize = layout.iter().map(|l| l.rows).sum();
        let mut touched = vec![false; total];
        let mut points = Vec::new();
        for c in (0..self.grid.cells()).filter(|c| self.grid.occupied[*c]) {
            let corner = self.grid.cell_corner(c);
            for k in 0..sub * sub * sub {
                let f = [k % sub, (k / sub) % sub, k / (sub * sub)];
                for a in 0..3 {
                    points.push(corner[a] + (f[a] as f32 + 0.5) / sub as f32 * size[a]);
                }
            }
            if points.len() >= 3 * DENSITY_CHUNK {
                enc.lookup(&points).rows.iter().for_each(|r| touched[*r as usize] = true);
                points.clear();
            }
        }
        enc.lookup(&points).rows.iter().for_each(|r| touched[*r as usize] = true);
        NgpUsage {
            grid_cells: self.grid.cells(),
            occupied_cells: self.grid.occupied_cells(),
            table_rows: layout.iter().map(|l| l.rows).collect(),
            used_rows: enc.used_rows(&touched),
        }
    }
}
