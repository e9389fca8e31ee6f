//! Rays to pixels: the ray batch, the samplers along rays, differentiable volume rendering
//! (padded and packed samples) and the photometric losses.

pub mod distortion;
pub mod losses;
pub mod packed;
pub mod ray_batch;
pub mod sampler;
pub mod volume;

pub use losses::{mse, nerfw_loss};
pub use packed::render_packed;
pub use ray_batch::RayBatch;
pub use sampler::{Spacing, sample_pdf, stratified};
pub use volume::{LAST_DELTA, MAX_OPTICAL_DEPTH, RenderOutput, compositing_weights, deltas, render_rays};
