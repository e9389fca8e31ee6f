//! State a model keeps beside its parameters (NGP's occupancy grid), handed to checkpoints as
//! plain values and named blobs so that the checkpoint code needs no per-model branch.

use std::collections::BTreeMap;

/// A model's non-parameter state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelState {
    /// Small numbers (stored in `checkpoint.json`; f64 round-trips exactly through JSON).
    pub values: BTreeMap<String, f64>,
    /// Named byte blobs (each stored in a file of its own, `<name>-<step>.bin`).
    pub blobs: BTreeMap<String, Vec<u8>>,
}

impl ModelState {
    /// The value `key`, or an error naming it.
    pub fn value(&self, key: &str) -> Result<f64, StateError> {
        self.values.get(key).copied().ok_or_else(|| StateError::Missing(key.to_owned()))
    }

    /// The blob `name`, or an error naming it.
    pub fn blob(&self, name: &str) -> Result<&[u8], StateError> {
        self.blobs.get(name).map(Vec::as_slice).ok_or_else(|| StateError::Missing(name.to_owned()))
    }
}

/// A state that does not fit the model it is restored into.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    #[error("the checkpoint has no `{0}` state for this model")]
    Missing(String),
    #[error("`{name}` does not fit the model: {reason}")]
    Mismatch { name: String, reason: String },
}
