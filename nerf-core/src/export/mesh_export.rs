//! The mesh export pipeline: the density on a lattice over the model's box, its level set
//! (`marching_tetrahedra`), optionally the largest components only and Taubin smoothing, then
//! vertex normals and colours. Everything here is in the model's coordinates; `world` maps
//! the result to the scene's.

use std::str::FromStr;

use nerf_data::{Aabb, SceneSplit};

use crate::export::components::keep_largest;
use crate::export::error::ExportError;
use crate::export::lattice::Lattice;
use crate::export::marching_tetrahedra::extract;
use crate::export::mesh::Mesh;
use crate::export::probe::FieldProbe;
use crate::export::smoothing::taubin;
use crate::export::surface_color::vertex_colors;
use crate::models::scene_model::SceneModel;

/// The density level a mesh is cut at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// Half the median density at the training views' expected-depth points (see `threshold`).
    Auto,
    Value(f32),
}

impl FromStr for Threshold {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        if s == "auto" {
            return Ok(Self::Auto);
        }
        match s.parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(Self::Value(v)),
            _ => Err(format!("{s:?} is neither `auto` nor a finite number")),
        }
    }
}

/// How the mesh is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshOptions {
    /// Lattice cells along the box's longest side.
    pub resolution: usize,
    /// Taubin smoothing iterations (0 = none).
    pub smooth: usize,
    /// Keep only this many of the largest connected components (0 = all).
    pub largest: usize,
    /// Render vertex colours (a ray per vertex).
    pub colors: bool,
}

/// What the mesh export did.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshReport {
    pub threshold: f32,
    /// `"nx×ny×nz"` cells.
    pub lattice: String,
    pub cell: f32,
    /// Lattice points above the threshold, of all.
    pub inside: (usize, usize),
    /// Connected components found (before `largest`).
    pub components: usize,
    /// Vertices whose colour ray saw nothing (grey).
    pub unseen: usize,
}

/// The box a mesh of `model` covers, in its coordinates: the box its field is defined on
/// (ngp's occupancy-grid box), else the scene box; for forward-facing scenes (NDC) the depth range of
/// the scene's bounds only, since NDC's far plane is at infinity.
pub fn mesh_box(model: &SceneModel, split: &SceneSplit) -> Aabb {
    let mut b = model.field_box().unwrap_or(split.scene_box);
    if let Some(ndc) = &split.ndc {
        let z = |depth: f32| ndc.from_world([0.0, 0.0, -depth])[2];
        b.min[2] = b.min[2].max(z(ndc.depth_bounds.0));
        b.max[2] = b.max[2].min(z(ndc.depth_bounds.1));
    }
    b
}

/// The mesh of `probe` at `threshold` over `mesh_box` (see the module doc).
pub fn mesh_field(
    probe: &dyn FieldProbe,
    mesh_box: Aabb,
    threshold: f32,
    options: &MeshOptions,
) -> Result<(Mesh, MeshReport), ExportError> {
    let lattice = Lattice::over(mesh_box, options.resolution)?;
    let (mut mesh, stats) = extract(&lattice, threshold, |points| probe.density(points));
    if mesh.triangles.is_empty() {
        return Err(ExportError::NoSurface {
            threshold,
            smallest: stats.smallest,
            largest: stats.largest,
            cells: lattice.describe(),
        });
    }
    let (kept, components) = if options.largest > 0 {
        keep_largest(&mesh, options.largest)
    } else {
        let (_, n) = crate::export::components::components(&mesh);
        (mesh, n)
    };
    mesh = kept;
    taubin(&mut mesh, options.smooth);
    mesh.normals = mesh.vertex_normals();
    let mut unseen = 0;
    if options.colors {
        let (colors, report) = vertex_colors(probe, &mesh, 3.0 * lattice.cell);
        mesh.colors = colors;
        unseen = report.unseen;
    }
    let report = MeshReport {
        threshold,
        lattice: lattice.describe(),
        cell: lattice.cell,
        inside: (stats.inside, stats.points),
        components,
        unseen,
    };
    Ok((mesh, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_parse_auto_or_a_number() {
        assert_eq!("auto".parse::<Threshold>(), Ok(Threshold::Auto));
        assert_eq!("2.5".parse::<Threshold>(), Ok(Threshold::Value(2.5)));
        assert!("NaN".parse::<Threshold>().is_err() && "high".parse::<Threshold>().is_err());
    }
}
