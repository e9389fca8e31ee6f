//! The embedded data: a procedural image for the 2D fit and a scene of three spheres.

pub mod image;
pub mod scene;
