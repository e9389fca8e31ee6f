//! Scene and image loading for the NeRF system.
//!
//! Everything here is plain Rust data (no Burn tensors): loaders return typed values and typed
//! errors ([`DataError`]) whose messages name the file, frame or key at fault.

mod atomic_file;
mod blender;
mod byte_image;
mod camera;
mod error;
mod image_data;
mod instant_ngp;
mod llff;
mod npy;
mod procedural_image;
mod procedural_scene;
mod ray_sampler;
mod rng;
mod scene;
mod scene_loader;
mod wild;

pub use atomic_file::{atomic_write, atomic_write_with};
pub use blender::load_blender;
pub use byte_image::ByteImage;
pub use camera::{Camera, Distortion, IDENTITY_POSE, Rays, look_at, ndc_rays};
pub use error::DataError;
pub use image_data::ImageData;
pub use instant_ngp::load_instant_ngp;
pub use llff::{load_llff, mean_pose};
pub use npy::{NpyArray, npy_bytes, parse_npy, read_npy};
pub use procedural_image::procedural_image;
pub use procedural_scene::{CAMERA_RADIUS, FOV_X, ProceduralScene, Sphere};
pub use ray_sampler::{BatchOptions, RayBatchCpu, camera_pixel_rays, camera_rays};
pub use rng::Rng;
pub use scene::{Aabb, Frame, LoadOptions, NdcSpace, SceneSplit, Split};
pub use scene_loader::{SceneFormat, detect_format, load_scene};
pub use wild::{Occluder, OccluderShape, WILD_STREAM, WildChange, WildManifest, WildOptions, make_wild, write_wild_blender};
