//! Vertex colours as the renders see them: each vertex is rendered by a short ray that looks
//! at it along its normal, from `reach` outside to `reach` inside, and gets the colour that
//! ray absorbed (divided by its opacity, so straight, not darkened by a thin surface). This
//! is what a camera facing the surface head-on would see there, view-dependent effects
//! included, which a bare colour query at the vertex (the level set, where the density is
//! still low and the colour least trained) does not give.

use nerf_data::RayBatchCpu;

use crate::export::mesh::Mesh;
use crate::export::probe::FieldProbe;

/// Rays per render call.
const CHUNK: usize = 1 << 15;

/// What [`vertex_colors`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColorReport {
    /// Vertices whose ray absorbed almost nothing (opacity < 1e-3): coloured mid-grey.
    pub unseen: usize,
}

/// Colours for `mesh`'s vertices (it must have normals), looking along `−normal`.
pub fn vertex_colors(probe: &dyn FieldProbe, mesh: &Mesh, reach: f32) -> (Vec<[f32; 3]>, ColorReport) {
    let mut colors = Vec::with_capacity(mesh.vertices.len());
    let mut unseen = 0;
    for (vertices, normals) in mesh.vertices.chunks(CHUNK).zip(mesh.normals.chunks(CHUNK)) {
        let mut rays = RayBatchCpu::default();
        for (v, n) in vertices.iter().zip(normals) {
            rays.origins.extend([0, 1, 2].map(|k| v[k] + reach * n[k]));
            rays.directions.extend(n.map(|x| -x));
            rays.near.push(0.0);
            rays.far.push(2.0 * reach);
            rays.colors.extend([0.0; 3]);
            rays.background.extend([0.0; 3]);
            rays.image.push(0);
        }
        let r = probe.render(&rays);
        for (i, &a) in r.opacity.iter().enumerate() {
            if a < 1e-3 {
                unseen += 1;
                colors.push([0.5; 3]);
            } else {
                colors.push([0, 1, 2].map(|k| (r.rgb[i * 3 + k] / a).clamp(0.0, 1.0)));
            }
        }
    }
    (colors, ColorReport { unseen })
}
