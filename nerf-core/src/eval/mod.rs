//! Evaluation: image metrics, rendering and scoring whole images and frames, and NeRF-W's
//! test-time appearance fit.

pub mod appearance_fit;
pub mod baseline;
pub mod frame_render;
pub mod frame_score;
pub mod image_render;
pub mod metrics;

pub use appearance_fit::{LATENT_FIT_STREAM, LatentFit, fit_appearance};
pub use baseline::{constant_image_psnr, constant_scene_psnr};
pub use frame_render::{FrameLayers, FrameRender, render_batch, render_frame};
pub use frame_score::{
    FrameScore, frame_quality, frame_quality_in, rgb_quality_in, score_frame, scored_columns, validate,
    validation_frames,
};
pub use image_render::{image_quality, psnr_on, render_image};
pub use metrics::{psnr, psnr_from_mse, ssim};
