//! NeRF (Mildenhall et al. 2020): the field and the coarse + fine model.

pub mod field;
pub mod method;
pub mod model;

pub use field::{NerfField, NerfFieldConfig};
pub use model::{NerfModel, NerfModelConfig, NerfOutput};
