//! From the field's coordinates to the scene's own: NDC undone for forward-facing scenes
//! (`NdcSpace::to_world`), then the loader's normalisation (`SceneSplit::to_source`: LLFF's
//! rescale and recentring; nothing for Blender, instant-ngp and the procedural scene). Meshes
//! and points written in these coordinates line up with the scene's cameras in other tools.

use nerf_data::{NdcSpace, SceneSplit, SourceTransform};

use nerf_data::vector::{cross, dot, sub};

use crate::export::mesh::Mesh;
use crate::export::point_cloud::PointCloud;

/// The map from a model's coordinates to its scene's source frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToWorld {
    pub ndc: Option<NdcSpace>,
    pub source: SourceTransform,
}

impl ToWorld {
    /// The map for models trained on `split`'s scene.
    pub fn of(split: &SceneSplit) -> Self {
        Self { ndc: split.ndc, source: split.to_source }
    }

    /// `p` in the source frame.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let world = match &self.ndc {
            Some(n) => n.to_world(p),
            None => p,
        };
        self.source.apply(world)
    }

    /// Whether the map reverses orientation near `p` (the sign of its Jacobian's determinant,
    /// by central differences): NDC does, since depth grows as `z_ndc` falls toward −1.
    pub fn flips_at(&self, p: [f32; 3]) -> bool {
        let h = 1e-3f32;
        let column = |k: usize| {
            let (mut a, mut b) = (p, p);
            a[k] += h;
            b[k] -= h;
            sub(self.apply(a), self.apply(b))
        };
        dot(column(0), cross(column(1), column(2))) < 0.0
    }

    /// Maps `mesh`'s vertices, rewinds its triangles where the map flips orientation and
    /// recomputes its normals.
    pub fn mesh(&self, mesh: &mut Mesh) {
        let Some(&first) = mesh.vertices.first() else {
            return;
        };
        let flips = self.flips_at(first);
        for v in &mut mesh.vertices {
            *v = self.apply(*v);
        }
        if flips {
            mesh.flip();
        }
        if !mesh.normals.is_empty() {
            mesh.normals = mesh.vertex_normals();
        }
    }

    /// Maps `cloud`'s points.
    pub fn points(&self, cloud: &mut PointCloud) {
        for p in &mut cloud.points {
            *p = self.apply(*p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::mesh::unit_cube;

    #[test]
    fn ndc_flips_orientation_and_a_similarity_does_not() {
        let ndc = NdcSpace { fx: 50.0, fy: 50.0, width: 64, height: 64, near: 1.0, depth_bounds: (1.0, 10.0) };
        let with_ndc = ToWorld { ndc: Some(ndc), source: SourceTransform::IDENTITY };
        assert!(with_ndc.flips_at([0.1, 0.2, 0.3]));
        let rigid = ToWorld {
            ndc: None,
            source: SourceTransform {
                rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
                translation: [3.0, 0.0, 0.0],
                scale: 2.5,
            },
        };
        assert!(!rigid.flips_at([0.1, 0.2, 0.3]));
        // A unit cube keeps volume · scale³ and stays outward-wound through either map.
        let mut m = unit_cube();
        rigid.mesh(&mut m);
        assert!((m.volume() - 2.5f64.powi(3)).abs() < 1e-4, "{}", m.volume());
        let mut small = unit_cube();
        small.vertices.iter_mut().for_each(|v| *v = v.map(|x| x * 0.1 - 0.05));
        with_ndc.mesh(&mut small);
        assert!(small.volume() > 0.0, "{}", small.volume());
    }
}
