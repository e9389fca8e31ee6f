//! Run configuration: the TOML schema, one file per table, its loader (`extends`, `--set`,
//! unknown-key and type checks naming file, line and key) and its semantic validation.
//!
//! The tables, in TOML order: the top level ([`run`]: `extends`, `backend`, `seed`), `[data]`
//! and `[data.wild]` (defined where their options live, in `nerf_data`), [`model`],
//! [`encoding`] (`[model.encoding]`), [`nerf`], [`ngp`], [`nerfw`], [`mpi`] (`[model.*]`),
//! [`train`] and [`eval`]. The full key reference is `configs/README.md`; a test checks that it
//! names every key.

mod auto;
pub mod encoding;
mod error;
pub mod eval;
mod key_check;
mod loader;
pub mod model;
pub mod mpi;
pub mod nerf;
pub mod nerfw;
pub mod ngp;
pub mod run;
mod suggest;
pub mod train;
mod validate;

pub use auto::Auto;
pub use encoding::{EncodingKind, EncodingSection};
pub use error::ConfigError;
pub use eval::{EvalAppearance, EvalSection};
pub use loader::{LoadedConfig, RENAMED_KEYS, fnv1a, fnv1a_bytes, load_config, load_config_str};
pub use model::{ModelKind, ModelSection};
pub use mpi::MpiSection;
pub use nerf::NerfSection;
pub use nerf_data::{Background, DataKind, DataSection, Holdout, WildOptions};
pub use nerfw::NerfwSection;
pub use ngp::NgpSection;
pub use run::{Backend, RunConfig};
pub use suggest::edit_distance;
pub use train::{DivergencePolicy, PoseSection, TrainSection};
pub use validate::Checks;
