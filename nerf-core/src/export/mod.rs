//! Exports of a trained field: a mesh (the level set of the density, as instant-ngp's and
//! nerfstudio's marching-cubes exports) and a point cloud (the training views' expected-depth
//! points), in the scene's own world coordinates.
//!
//! | file | what |
//! |---|---|
//! | `probe` | [`probe::FieldProbe`]: densities and renders; [`probe::ModelProbe`] for NeRF and ngp |
//! | `analytic_probe` | the procedural scene, exact: the tests' oracle |
//! | `lattice`, `marching_tetrahedra` | the sampling lattice and the level set on it |
//! | `mesh`, `components`, `smoothing` | the mesh, its volume and holes; largest components; Taubin |
//! | `surface_color`, `point_cloud`, `threshold` | vertex colours, the point cloud, `--threshold auto` |
//! | `mesh_export` | the pipeline and its options |
//! | `world` | the model's coordinates → the scene's (NDC and the loader's normalisation undone) |
//! | `ply`, `obj` | the file formats |

pub mod analytic_probe;
pub mod components;
pub mod error;
pub mod lattice;
pub mod marching_tetrahedra;
pub mod mesh;
pub mod mesh_export;
pub mod obj;
pub mod ply;
pub mod point_cloud;
pub mod probe;
pub mod smoothing;
pub mod surface_color;
pub mod threshold;
pub mod world;

pub use error::ExportError;
pub use mesh::Mesh;
pub use mesh_export::{MeshOptions, MeshReport, Threshold, mesh_box, mesh_field};
pub use point_cloud::{PointCloud, PointCloudOptions, point_cloud};
pub use probe::{FieldProbe, ModelProbe, RenderedRays};
pub use threshold::auto_threshold;
pub use world::ToWorld;
