//! The target of an image fit.

use std::path::Path;

use anyhow::Result;
use nerf_core::config::RunConfig;
use nerf_data::{ImageData, procedural_image};

/// `data.path`, or the embedded procedural image when it is empty.
pub fn load_image(config: &RunConfig) -> Result<ImageData> {
    if config.data.path.is_empty() {
        return Ok(procedural_image(config.data.image_size));
    }
    Ok(ImageData::load(Path::new(&config.data.path))?)
}
