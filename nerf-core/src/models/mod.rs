//! The scene methods, each a folder behind the two traits of [`method`] and registered once
//! in [`scene_model`] ([`SceneModel`], [`SceneModelConfig`]): plain NeRF ([`nerf`]),
//! instant-ngp ([`ngp`], with its occupancy grid and ray marcher), NeRF in the Wild's
//! additions to it ([`nerfw`]) and the multiplane image with Stereo Magnification's network
//! ([`mpi`]). [`camera_opt`] refines the training cameras' poses while fitting.

pub mod camera_opt;
pub mod forward_options;
pub mod method;
pub mod model_state;
pub mod mpi;
pub mod nerf;
pub mod nerfw;
pub mod ngp;
pub mod scene_model;
pub mod scene_output;

pub use forward_options::ForwardOptions;
pub use method::{AdamSettings, GroupSchedule, MethodConfig, ParamGroup, SceneMethod};
pub use model_state::{ModelState, StateError};
pub use scene_model::{RecordError, SceneModel, SceneModelConfig};
pub use scene_output::SceneOutput;
