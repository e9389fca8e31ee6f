//! The embedded data: a procedural image for the 2D fit and a scene of three spheres (under an
//! optional far sky: the unbounded variant).

pub mod image;
pub mod scene;
pub mod sky;
