//! The NeRF system's core: encodings, fields, samplers, the volume renderer, metrics, configs
//! and trainers, written once against Burn's runtime [`Device`](burn::prelude::Device) so the
//! same code runs on every backend. Only `nerf-cli` names a backend.

mod activation;
mod appearance;
mod appearance_fit;
mod chunked_select;
pub mod config;
mod coordinate_field;
pub mod encoding;
mod image_fitter;
mod latent_table;
pub mod metrics;
mod mlp;
mod mpi;
mod mpi_compositor;
pub mod mpi_geometry;
mod mpi_model;
mod mpi_net;
mod plane_sweep;
mod stereo_fitter;
mod nerf_field;
mod nerf_model;
mod ngp_field;
mod ngp_model;
mod occupancy_grid;
pub mod ray_marcher;
pub mod renderer;
pub mod sampler;
mod scene_fitter;
mod scene_model;
pub mod scene_source;
mod transient_head;

pub use activation::{Activation, OutputActivation};
pub use appearance::Appearance;
pub use appearance_fit::{LATENT_FIT_STREAM, LatentFit, fit_appearance};
pub use latent_table::{LATENT_INIT_STD, LatentTable};
pub use transient_head::TransientHead;
pub use chunked_select::{SELECT_CHUNK, select_rows};
pub use nerf_data::{Camera, Distortion, IDENTITY_POSE, Rays, Rng, ndc_rays};
pub use coordinate_field::{CoordinateField, CoordinateFieldConfig};
pub use encoding::{
    Encoding, EncodingConfig, FrequencyEncoding, FrequencyEncodingConfig, GaussianEncoding,
    GaussianEncodingConfig, HashEncoding, HashEncodingConfig, HashLookup, IdentityEncoding, IdentityEncodingConfig,
};
pub use image_fitter::{
    FitError, FitEvent, ImageFit, StepReport, StopReason, fit_image, image_quality, psnr_on,
    render_image,
};
pub use mlp::{Mlp, MlpConfig};
pub use mpi::{Mpi, MpiSamples, logit, sample_planes};
pub use mpi_compositor::{Compositing, MIN_TRANSMITTANCE, over_composite, volume_composite};
pub use mpi_geometry::{MpiGeometry, MpiNdc, PlaneSamples, apply_homography, plane_depths};
pub use mpi_model::{MpiModel, MpiModelConfig, MpiOutput};
pub use mpi_net::{MpiNet, MpiNetConfig};
pub use plane_sweep::plane_sweep_volume;
pub use stereo_fitter::{StereoFit, StereoView, fit_stereo, nearest_frames};
pub use nerf_field::{DensityActivation, FieldOutput, NerfField, NerfFieldConfig};
pub use nerf_model::{NerfModel, NerfModelConfig, NerfOutput, RayBatch};
pub use ngp_field::{NgpField, NgpFieldConfig, WildFieldConfig};
pub use ngp_model::{NgpModel, NgpModelConfig, NgpOutput, NgpSizing, NgpUsage, TransientRender, box_pixels};
pub use occupancy_grid::{GridQuery, OccupancyGrid};
pub use scene_model::{SceneModel, SceneModelConfig, SceneOutput};
pub use renderer::{Background, RenderOutput, TransientSamples, WildRender};
pub use sampler::Spacing;
pub use scene_fitter::{
    FrameLayers, FrameRender, FrameScore, SceneEvent, SceneFit, TrainState, fit_scene, optimizer, frame_quality, frame_quality_in, render_batch,
    render_frame, score_frame, validate,
};
