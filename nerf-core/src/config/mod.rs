//! Run configuration: the TOML schema, its loader (`extends`, `--set`, unknown-key and type
//! checks naming file, line and key) and its semantic validation.
//!
//! The full key reference is `configs/README.md`; a test checks that it names every key.

mod auto;
mod error;
mod key_check;
mod loader;
mod schema;
mod suggest;
mod validate;

pub use auto::Auto;
pub use error::ConfigError;
pub use loader::{LoadedConfig, load_config, load_config_str};
pub use schema::{
    Backend, DataKind, DataSection, DivergencePolicy, EncodingKind, EncodingSection, EvalAppearance, EvalSection,
    Holdout, ModelKind, ModelSection, MpiSection, NerfSection, NgpSection, RunConfig, TrainSection, WildModelSection, WildSection,
};
pub use suggest::edit_distance;

pub use crate::renderer::Background;
