//! The NeRF system's core: encodings, fields, samplers, the volume renderer, metrics, configs
//! and trainers, written once against Burn's runtime [`Device`](burn::prelude::Device) so the
//! same code runs on every backend. Only `nerf-cli` names a backend.

mod activation;
pub mod config;
mod coordinate_field;
mod encoding;
mod image_fitter;
pub mod metrics;
mod mlp;
mod nerf_field;
mod nerf_model;
pub mod renderer;
pub mod sampler;
mod scene_fitter;
pub mod scene_source;

pub use activation::{Activation, OutputActivation};
pub use nerf_data::{Camera, Distortion, IDENTITY_POSE, Rays, Rng, ndc_rays};
pub use coordinate_field::{CoordinateField, CoordinateFieldConfig};
pub use encoding::{
    Encoding, EncodingConfig, FrequencyEncoding, FrequencyEncodingConfig, GaussianEncoding,
    GaussianEncodingConfig, IdentityEncoding, IdentityEncodingConfig,
};
pub use image_fitter::{
    FitError, FitEvent, ImageFit, StepReport, StopReason, fit_image, image_quality, psnr_on,
    render_image,
};
pub use mlp::{Mlp, MlpConfig};
pub use nerf_field::{DensityActivation, FieldOutput, NerfField, NerfFieldConfig};
pub use nerf_model::{NerfModel, NerfModelConfig, NerfOutput, RayBatch};
pub use renderer::{Background, RenderOutput};
pub use sampler::Spacing;
pub use scene_fitter::{
    FrameRender, SceneEvent, SceneFit, TrainState, fit_scene, frame_quality, render_batch, render_frame, validate,
};
