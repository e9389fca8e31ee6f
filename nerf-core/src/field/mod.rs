//! Fields and their parts: the MLP, the activations (with what a field returns per sample) and
//! the coordinate field of the 2D image fit.

pub mod activation;
pub mod coordinate_field;
pub mod mlp;

pub use activation::{Activation, DensityActivation, FieldOutput, OutputActivation};
pub use coordinate_field::{CoordinateField, CoordinateFieldConfig};
pub use mlp::{Mlp, MlpConfig};
