//! instant-ngp (Müller et al. 2022): the hash-grid field, the occupancy grid, the ray marcher
//! (with mip-NeRF 360's scene contraction for unbounded scenes), the model with its `"auto"`
//! sizing and its usage report.

pub mod contraction;
pub mod empty_blocks;
pub mod field;
pub mod method;
pub mod model;
pub mod occupancy_grid;
pub mod ray_marcher;
pub mod sizing;
pub mod usage;
pub mod visibility;

pub use contraction::SceneContraction;
pub use field::{NgpField, NgpFieldConfig};
pub use model::{NgpModel, NgpModelConfig, NgpOutput};
pub use occupancy_grid::{GridQuery, OccupancyGrid};
pub use ray_marcher::{BoundedRay, MarchOptions, PackedSamples, march, peek_jitters, transmittance_mask};
pub use sizing::{NgpSizing, box_pixels};
pub use usage::NgpUsage;
