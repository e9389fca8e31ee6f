//! Scene and image loading for the NeRF system.
//!
//! Everything here is plain Rust data (no Burn tensors): loaders return typed values and typed
//! errors ([`DataError`]) whose messages name the file, frame or key at fault.

mod atomic_file;
mod error;
mod image_data;
mod procedural_image;

pub use atomic_file::{atomic_write, atomic_write_with};
pub use error::DataError;
pub use image_data::ImageData;
pub use procedural_image::procedural_image;
