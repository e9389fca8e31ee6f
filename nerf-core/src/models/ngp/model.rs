//! The instant-ngp model (Müller et al. 2022): march each ray through the occupancy grid,
//! drop samples behind opaque surfaces (early termination, from a gradient-free density
//! pass), evaluate the field (an encoding, the hash grid by default, and two tiny MLPs) on
//! the samples that are left, composite them. Its sizes follow the scene (`sizing.rs`); it
//! owns its training hooks (the occupancy grid updates) and the state checkpoints keep beside
//! its weights.
//!
//! Marching runs on the host (`ray_marcher.rs`) or on the device (`kernels/ray_march.rs`: a
//! count pass, a fill pass, early termination's counts), as `model.ngp.marcher` says; the two
//! keep the same samples, so the rest of the forward pass is the same either way.

use burn::prelude::*;
use nerf_data::{Aabb, RayBatchCpu, Rng};
use serde::{Deserialize, Serialize};

use crate::config::ngp::{Contraction, Marcher};
use crate::encoding::SpatialPoints;
use crate::encoding::spherical_harmonics_rows;
use crate::kernels::{
    Kernels, MarchGrid, PackedLayout, cube, packed_composite, packed_composite_on, ray_march_count, ray_march_fill,
    ray_transmittance_count, rays_tensor, starts_within_budget,
};
use crate::models::camera_opt::PoseCorrections;
use crate::models::forward_options::ForwardOptions;
use crate::models::nerfw::appearance::Appearance;
use crate::models::nerfw::composite::render_packed_nerfw;
use crate::models::nerfw::transient_render::TransientRender;
use crate::models::ngp::contraction::SceneContraction;
use crate::models::ngp::field::{NgpField, NgpFieldConfig};
use crate::models::ngp::occupancy_grid::OccupancyGrid;
use crate::models::ngp::ray_marcher::{MarchOptions, PackedSamples, march, peek_jitters, transmittance_mask_in_rounds};
use crate::models::ngp::sizing::NgpSizing;
use crate::ops::chunked_select::select_rows;
use crate::render::distortion::packed_distortion;
use crate::render::packed::render_packed;
use crate::render::volume::RenderOutput;

/// [`ModelState`](crate::models::ModelState) names: the occupancy grid's densities (a blob), its update count and
/// [`NgpModel::culled`] (values).
pub const OCCUPANCY: &str = "occupancy";
pub const OCCUPANCY_UPDATES: &str = "occupancy_updates";
pub const CULLED: &str = "culled";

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
    /// Unbounded scenes: the box is contracted space (checkpoints written before it lack it).
    #[serde(default)]
    pub contraction: Contraction,
    /// Where rays are marched (checkpoints written before it lack it: `auto`).
    #[serde(default)]
    pub marcher: Marcher,
    /// Weight of the distortion loss in training (checkpoints written before it lack it: 0;
    /// not written when 0, so their shapes keep their bytes and checksums).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub distortion: f32,
    /// Cone stepping of an unbounded model (as `distortion`: absent means 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub cone_angle: f32,
    /// What the `"auto"` sizing saw and chose (`from_run` fills it; checkpoints written
    /// before it was stored lack it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sizing: Option<NgpSizing>,
    /// Training images whose poses are refined (`[train.pose]`; absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose_images: Option<usize>,
}

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

impl NgpModelConfig {
    /// Builds the model with every grid cell occupied.
    pub fn init(&self, device: &Device) -> NgpModel {
        let aabb = Aabb { min: self.aabb_min, max: self.aabb_max };
        NgpModel {
            field: self.field.init(device),
            grid: OccupancyGrid::new(self.grid_resolution, aabb, self.grid_density_threshold, self.grid_decay),
            pose: self.pose_images.map(|n| PoseCorrections::new(n, device)),
            culled: 1.0,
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
    /// The weighted distortion loss of a training batch (`model.ngp.distortion > 0`).
    pub regulariser: Option<Tensor<1>>,
}

impl NgpOutput {
    /// The render of rays none of whose samples survived (`ray_start` all zero): each ray its
    /// background, through the packed renderer so the output has its usual shapes.
    fn background_only(ray_start: &[usize], background: Tensor<2>, marched: usize) -> Self {
        let device = background.device();
        let zeros = Tensor::zeros([1], &device);
        let render = render_packed(zeros, Tensor::zeros([1, 3], &device), ray_start, &[], &[], background);
        Self { render, rays: ray_start.len() - 1, marched, samples: 0, transient: None, regulariser: None }
    }
}

/// The instant-ngp model: the field (encoding + two MLPs) and its occupancy grid.
#[derive(Module, Debug)]
pub struct NgpModel {
    pub field: NgpField,
    /// The training cameras' pose corrections (`[train.pose]`).
    pub pose: Option<PoseCorrections>,
    /// Updated before training steps ([`before_step`](Self::before_step)), saved with
    /// checkpoints; not a parameter.
    #[module(skip)]
    pub grid: OccupancyGrid,
    /// The fraction of samples early termination culled when it last ran (training runs it
    /// while this is ≥ 0.2, and every 8 steps otherwise); saved with checkpoints.
    #[module(skip)]
    pub culled: f64,
    /// The (resolved) configuration it was built from; checkpoints store it.
    #[module(skip)]
    pub config: NgpModelConfig,
}

/// Points per density pass (bounds memory).
pub(crate) const DENSITY_CHUNK: usize = 1 << 16;

/// Most bytes any one per-sample tensor of a render call may take. wgpu binds at most
/// `max_storage_buffer_binding_size` bytes per buffer (128 MiB by default), and a buffer past
/// it cannot be allocated at all: a validation chunk of 4 096 rays through a still-full
/// occupancy grid marched 2.4 M samples, whose `[N, 16]` features (153 MB) failed there.
pub const RENDER_TENSOR_BYTES: usize = 64 << 20;

impl NgpModel {
    /// The contraction of an unbounded model (`None`: a bounded one).
    pub fn contraction(&self) -> Option<SceneContraction> {
        (self.config.contraction == Contraction::Mipnerf360).then(|| SceneContraction::new(&self.grid.aabb))
    }

    /// Where the field (and the occupancy grid) sees world point `p`: `p` itself, or its
    /// contracted position.
    pub fn field_position(&self, p: [f32; 3]) -> [f32; 3] {
        self.contraction().map_or(p, |c| c.contract(p))
    }

    /// Densities at world points `points` `[n · 3]`, without gradients, in chunks.
    pub fn density_at(&self, points: &[f32]) -> Vec<f32> {
        match self.contraction() {
            None => self.density_at_field(points),
            Some(c) => {
                let inside: Vec<f32> = points.chunks_exact(3).flat_map(|p| c.contract([p[0], p[1], p[2]])).collect();
                self.density_at_field(&inside)
            }
        }
    }

    /// Densities at field positions `points` `[n · 3]` (contracted ones in an unbounded model).
    pub fn density_at_field(&self, points: &[f32]) -> Vec<f32> {
        let field = self.field.valid();
        let mut out = Vec::with_capacity(points.len() / 3);
        for chunk in points.chunks(DENSITY_CHUNK * 3) {
            let points = field.position_encoding.prepare(chunk);
            let (sigma, _) = field.density(&points);
            out.extend(sigma.into_data().convert::<f32>().iter::<f32>());
        }
        out
    }

    /// One occupancy grid update (see `OccupancyGrid::query`).
    pub fn update_occupancy(&mut self, rng: &mut Rng, warmup: usize, fraction: f64) {
        let query = self.grid.query(rng, warmup, fraction);
        let sigma = self.density_at_field(&query.points);
        self.grid.apply(&query, &sigma);
    }

    /// Samples per render call: as many as keep the widest per-sample `f32` tensor of a
    /// forward pass (the encoded positions; the hash grid's tensor path's corner rows, `8·L·F`;
    /// the MLPs' hidden layers) within [`RENDER_TENSOR_BYTES`]. A render passes it as its
    /// [`ForwardOptions::sample_budget`], so a chunk of rays is rendered in as many calls as
    /// its samples need, whatever the occupancy grid holds.
    pub fn render_sample_budget(&self) -> usize {
        let (encoding, f) = (&self.field.position_encoding, &self.config.field);
        let widest = [
            encoding.widest_features(),
            f.density_width,
            f.color_width,
            f.nerfw.transient_width,
            1 + f.geo_features + 16,
        ]
        .into_iter()
        .max()
        .unwrap_or(1)
        .max(1);
        (RENDER_TENSOR_BYTES / 4 / widest).max(1)
    }

    /// Marches the rays; `rng = Some` jitters the first step (training).
    pub fn march(&self, rays: &RayBatchCpu, sample_budget: usize, rng: Option<&mut Rng>) -> PackedSamples {
        let options = MarchOptions {
            step: self.config.step,
            max_samples: self.config.max_samples,
            sample_budget,
            contraction: self.contraction(),
            cone_angle: self.config.cone_angle,
        };
        march(rays, &self.grid.aabb, Some(&self.grid), options, rng)
    }

    /// Whether [`forward`](Self::forward) marches on the device (`model.ngp.marcher`): with the
    /// fused kernels, in a bounded scene without a transient field, when the marcher is
    /// `"device"`, or `"auto"` on a `Cube` device (wgpu, CUDA).
    pub fn marches_on_device(&self) -> bool {
        let encoding = &self.field.position_encoding;
        let eligible =
            encoding.kernels() == Kernels::Fused && self.contraction().is_none() && self.field.transient.is_none();
        eligible
            && match self.config.marcher {
                Marcher::Host => false,
                Marcher::Device => true,
                Marcher::Auto => cube::is_cube(&self.field.device()),
            }
    }

    /// Densities of positions `[n, 3]` already on the device, without gradients, in calls of
    /// at most [`render_sample_budget`](Self::render_sample_budget) points.
    fn density_on_device(&self, positions: &Tensor<2>) -> Tensor<1> {
        let field = self.field.valid();
        let n = positions.dims()[0];
        let chunk = self.render_sample_budget().max(1);
        let parts: Vec<Tensor<1>> = (0..n)
            .step_by(chunk)
            .map(|start| {
                let count = chunk.min(n - start);
                let p = positions.clone().narrow(0, start, count);
                field.density(&SpatialPoints::Positions { count, positions: Box::new(p) }).0
            })
            .collect();
        Tensor::cat(parts, 0)
    }

    /// [`forward`](Self::forward) with the device marcher (`kernels/ray_march.rs`): the rays go
    /// up, the samples are made, culled and composited on the device; what comes back are the
    /// rays' sample counts (after marching, and after early termination when it runs).
    fn forward_device(&self, rays: &RayBatchCpu, options: &ForwardOptions, rng: Option<&mut Rng>) -> NgpOutput {
        let device = self.field.device();
        let inner = device.clone().inner();
        // The host marcher's draws: one per ray marched (taken from `rng` once the budget has
        // said how many rays that is).
        let jitter = peek_jitters(rays.len(), rng.as_deref());
        let grid = MarchGrid::new(&self.grid, self.config.step, self.config.max_samples);
        let ray_tensor = rays_tensor(&rays.origins, &rays.directions, &rays.near, &rays.far, &jitter, &inner);
        let counts = ray_march_count(ray_tensor.clone(), &grid);
        let starts = starts_within_budget(&counts, options.sample_budget);
        let n_rays = starts.len() - 1;
        assert!(n_rays < 1 << 24, "{n_rays} rays in one call: the device marcher's ray index is an f32");
        if let Some(g) = rng {
            for _ in 0..n_rays {
                g.uniform();
            }
        }
        let mut samples = ray_march_fill(ray_tensor.clone(), &grid, starts);
        let marched = samples.len();
        if options.early_stop && self.config.early_stop > 0.0 && !samples.is_empty() {
            let sigma = self.density_on_device(&samples.positions);
            let kept =
                ray_transmittance_count(sigma, samples.t_delta.clone(), &samples.ray_start, self.config.early_stop);
            let starts = starts_within_budget(&kept, 0);
            if starts[n_rays] < marched {
                samples = ray_march_fill(ray_tensor, &grid, starts);
            }
        }
        let background =
            Tensor::<2>::from_data(TensorData::new(rays.background[..n_rays * 3].to_vec(), [n_rays, 3]), &device);
        let count = samples.len();
        if samples.is_empty() {
            return NgpOutput::background_only(&samples.ray_start, background, marched);
        }
        // Each ray's view encoding, gathered per sample on the device.
        let sh_rays = spherical_harmonics_rows(&rays.directions[..n_rays * 3]);
        let sh_rays = Tensor::<2>::from_data(TensorData::new(sh_rays, [n_rays, 16]), &device);
        let sh = sh_rays.select(0, samples.ray.clone().int());
        let images: Vec<i32> = match options.appearance {
            Appearance::PerImage | Appearance::PerImageStatic => (0..n_rays)
                .flat_map(|r| {
                    let k = samples.ray_start[r + 1] - samples.ray_start[r];
                    std::iter::repeat_n(rays.image[r] as i32, k)
                })
                .collect(),
            _ => Vec::new(),
        };
        let points = SpatialPoints::Positions { count, positions: Box::new(samples.positions) };
        let (out, _) = self.field.forward_nerfw(&points, sh, &options.appearance, &images);
        let r = packed_composite_on(out.sigma, out.rgb, background, samples.t_delta, &samples.ray_start);
        let render = RenderOutput { rgb: r.rgb, depth: r.depth, opacity: r.opacity, weights: None };
        NgpOutput { render, rays: n_rays, marched, samples: count, transient: None, regulariser: None }
    }

    /// The samples of `packed` rebuilt as tensors from the pose corrections, in field space
    /// (see `models/camera_opt`): `P = o'(τ) + t·d'(ω)` from the rays as `given`, contracted
    /// in an unbounded scene. Their values are the marched positions' (to float rounding);
    /// encoding them gives the corrections a gradient.
    ///
    /// # Shapes
    /// - returns `[packed.len(), 3]`
    fn pose_positions(&self, pose: &PoseCorrections, given: &RayBatchCpu, packed: &PackedSamples) -> Tensor<2> {
        let device = self.field.device();
        let (n_rays, n) = (packed.rays(), packed.len());
        let t2 = |v: &[f32], rows: usize, cols: usize| {
            Tensor::<2>::from_data(TensorData::new(v[..rows * cols].to_vec(), [rows, cols]), &device)
        };
        let images: Vec<i32> = given.image[..n_rays].iter().map(|i| *i as i32).collect();
        let (o, d) = pose.correct_rows(t2(&given.origins, n_rays, 3), t2(&given.directions, n_rays, 3), &images);
        let rows: Vec<i32> = packed.ray.iter().map(|r| *r as i32).collect();
        let world = select_rows(o, &rows) + select_rows(d, &rows) * t2(&packed.t, n, 1);
        match self.contraction() {
            Some(c) => c.contract_rows(world),
            None => world,
        }
    }

    /// Renders a batch (see the module doc). `options.sample_budget` caps the samples per
    /// batch by rendering only the first rays (0 = all rays); `options.early_stop` runs the
    /// gradient-free density pass for early ray termination (when the config's
    /// `early_stop > 0`; it sees the static density only). `options.appearance` picks the
    /// NeRF-W latents ([`Appearance::PerImage`] reads `rays.image`, which must index training
    /// images). Without `rng` (a render, not a training step) a NeRF-W render also composites
    /// each field alone.
    pub fn forward(&self, rays: &RayBatchCpu, options: &ForwardOptions, rng: Option<&mut Rng>) -> NgpOutput {
        let pose = self.pose.as_ref().filter(|_| options.train_poses);
        // The distortion loss reads the host marcher's ray distances.
        let distortion = (rng.is_some() && self.config.distortion > 0.0).then_some(self.config.distortion);
        if self.marches_on_device() && pose.is_none() && distortion.is_none() {
            return self.forward_device(rays, options, rng);
        }
        // Pose refinement: the corrected rays are marched (camera_opt's module doc).
        let corrected = pose.map(|p| p.correct_host(rays));
        let given = rays;
        let rays = corrected.as_ref().unwrap_or(rays);
        let device = self.field.device();
        let rendering = rng.is_none();
        let (early_stop, appearance) = (options.early_stop, &options.appearance);
        let marched = self.march(rays, options.sample_budget, rng);
        let n_rays = marched.rays();
        let marched_count = marched.len();
        let packed = if early_stop && self.config.early_stop > 0.0 && !marched.is_empty() {
            // Gradient-free and chunked, so memory stays bounded however many samples survive
            // the grid (early in training almost all of them).
            let keep = transmittance_mask_in_rounds(&marched, |p| self.density_at_field(p), self.config.early_stop);
            marched.filter(&keep)
        } else {
            marched
        };
        // With pose corrections the samples are encoded from tensors that carry their gradient.
        let points = match pose.filter(|_| !packed.is_empty()) {
            Some(p) => {
                let positions = self.pose_positions(p, given, &packed);
                SpatialPoints::Positions { count: packed.len(), positions: Box::new(positions) }
            }
            None => self.field.position_encoding.prepare(&packed.positions),
        };
        let background =
            Tensor::<2>::from_data(TensorData::new(rays.background[..n_rays * 3].to_vec(), [n_rays, 3]), &device);
        if packed.is_empty() {
            return NgpOutput::background_only(&packed.ray_start, background, marched_count);
        }
        let dirs: Vec<f32> =
            packed.ray.iter().flat_map(|r| rays.directions[r * 3..r * 3 + 3].iter().copied()).collect();
        let sh = Tensor::<2>::from_data(TensorData::new(spherical_harmonics_rows(&dirs), [packed.len(), 16]), &device);
        let images: Vec<i32> = match appearance {
            Appearance::PerImage | Appearance::PerImageStatic => {
                packed.ray.iter().map(|r| rays.image[*r] as i32).collect()
            }
            _ => Vec::new(),
        };
        let (out, transient) = self.field.forward_nerfw(&points, sh, appearance, &images);
        let regulariser = distortion.filter(|_| packed.s.len() == packed.len()).map(|weight| {
            let diagonal = (0..3).map(|a| (self.grid.aabb.max[a] - self.grid.aabb.min[a]).powi(2)).sum::<f32>().sqrt();
            packed_distortion(out.sigma.clone(), &packed.ray_start, &packed.delta, &packed.s, &packed.ds, diagonal)
                * weight
        });
        match transient {
            None if self.field.position_encoding.kernels() == Kernels::Fused => {
                let samples = packed.len();
                // The packed samples are not needed after this: their layout moves into the op.
                let layout = PackedLayout { ray_start: packed.ray_start, t: packed.t, delta: packed.delta };
                let r = packed_composite(out.sigma, out.rgb, background, &layout);
                let render = RenderOutput { rgb: r.rgb, depth: r.depth, opacity: r.opacity, weights: None };
                NgpOutput { render, rays: n_rays, marched: marched_count, samples, transient: None, regulariser }
            }
            None => {
                let render = render_packed(out.sigma, out.rgb, &packed.ray_start, &packed.t, &packed.delta, background);
                let samples = packed.len();
                NgpOutput { render, rays: n_rays, marched: marched_count, samples, transient: None, regulariser }
            }
            Some(tr) => {
                let w = &self.config.field.nerfw;
                let r = render_packed_nerfw(
                    out.sigma,
                    out.rgb,
                    &tr,
                    w.beta_min,
                    rendering,
                    &packed.ray_start,
                    &packed.t,
                    &packed.delta,
                    background,
                );
                let transient = TransientRender {
                    beta: r.beta,
                    sigma: tr.sigma,
                    static_only: r.static_only,
                    transient_only: r.transient_only,
                    density_weight: w.transient_density_weight,
                };
                NgpOutput {
                    render: r.full,
                    rays: n_rays,
                    marched: marched_count,
                    samples: packed.len(),
                    transient: Some(transient),
                    regulariser,
                }
            }
        }
    }
}
