//! Scene and image loading for the NeRF system.
//!
//! Everything here is plain Rust data (no Burn tensors): loaders return typed values and typed
//! errors ([`DataError`]) whose messages name the file, frame or key at fault.
//!
//! | module | what |
//! |---|---|
//! | `data_section`, `data_kind`, `background`, `wild` | the `[data]` and `[data.wild]` tables, read by every loader |
//! | [`formats`] | one file per scene format (Blender, instant-ngp, LLFF, COLMAP, `.npy`) and [`formats::load_split`] |
//! | `procedural` | the embedded image and the three-sphere scene (and its unbounded variant under a sky) |
//! | `camera`, `ray_sampler`, `scene` | cameras and rays, seeded ray batches, posed splits |
//! | `image_data`, `byte_image`, `atomic_file` | float and 8-bit images, atomic writes |
//! | `rng`, `vector`, `names`, `error` | the seeded generator, 3-vector helpers, config spellings, errors |

pub mod alignment;
mod atomic_file;
mod background;
mod byte_image;
mod camera;
mod data_kind;
mod data_section;
mod error;
pub mod formats;
mod image_data;
pub mod names;
mod paths;
mod pose_noise;
mod procedural;
mod ray_sampler;
mod rng;
mod scene;
pub mod vector;
mod wild;

pub use alignment::axis_angle;
pub use atomic_file::{atomic_write, atomic_write_with, remove_stale_temporaries};
pub use background::Background;
pub use byte_image::ByteImage;
pub use camera::{Camera, Distortion, IDENTITY_POSE, Rays, look_at, ndc_rays};
pub use data_kind::DataKind;
pub use data_section::{DataSection, Holdout};
pub use error::DataError;
pub use formats::colmap::options::ColmapOptions;
pub use formats::llff::mean_pose;
pub use formats::npy::{NpyArray, npy_bytes, parse_npy, read_npy};
pub use formats::{detect_kind, load_scene, load_split, load_val_split};
pub use image_data::ImageData;
pub use paths::join_inside;
pub use pose_noise::{PoseNoise, perturb_poses};
pub use procedural::image::procedural_image;
pub use procedural::scene::{CAMERA_RADIUS, FOV_X, ProceduralScene, Sphere};
pub use procedural::sky::{SKY_RADIUS, Sky};
pub use ray_sampler::{BatchOptions, RayBatchCpu, camera_pixel_rays, camera_rays};
pub use rng::Rng;
pub use scene::{Aabb, Frame, NdcSpace, SceneSplit, SourceTransform, Split};
pub use wild::{
    Occluder, OccluderShape, WILD_STREAM, WildChange, WildManifest, WildOptions, make_wild, write_wild_blender,
};
