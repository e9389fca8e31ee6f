//! A triangle mesh with optional per-vertex normals and colours, and the measures the tests
//! check it by: enclosed volume (divergence theorem), area, and edges that are not shared by
//! exactly two triangles (a closed, manifold surface has none).

use std::collections::HashMap;

use nerf_data::vector::{cross, dot, sub};

/// Triangles index `vertices`; each is wound counter-clockwise seen from outside (its normal
/// `(b − a) × (c − a)` points out of the solid).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// Empty, or one unit normal per vertex.
    pub normals: Vec<[f32; 3]>,
    /// Empty, or one linear RGB colour in `[0, 1]` per vertex.
    pub colors: Vec<[f32; 3]>,
}

impl Mesh {
    fn corners(&self, t: &[u32; 3]) -> [[f32; 3]; 3] {
        t.map(|i| self.vertices[i as usize])
    }

    /// The signed volume enclosed, `Σ a · (b × c) / 6` over triangles (in f64): the volume of
    /// the solid for a closed, outward-wound mesh.
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = self.corners(t).map(|p| p.map(f64::from));
                a[0] * (b[1] * c[2] - b[2] * c[1])
                    + a[1] * (b[2] * c[0] - b[0] * c[2])
                    + a[2] * (b[0] * c[1] - b[1] * c[0])
            })
            .sum::<f64>()
            / 6.0
    }

    /// Total triangle area.
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = self.corners(t);
                let n = cross(sub(b, a), sub(c, a));
                0.5 * f64::from(dot(n, n)).sqrt()
            })
            .sum()
    }

    /// How many edges are used by one triangle only (holes) and by more than two.
    pub fn open_and_nonmanifold_edges(&self) -> (usize, usize) {
        let mut uses: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *uses.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        (uses.values().filter(|&&n| n == 1).count(), uses.values().filter(|&&n| n > 2).count())
    }

    /// Area-weighted vertex normals of the outward-wound triangles (zero where a vertex has
    /// only degenerate triangles).
    pub fn vertex_normals(&self) -> Vec<[f32; 3]> {
        let mut n = vec![[0.0f32; 3]; self.vertices.len()];
        for t in &self.triangles {
            let [a, b, c] = self.corners(t);
            let f = cross(sub(b, a), sub(c, a)); // length = 2 · area
            for &i in t {
                for k in 0..3 {
                    n[i as usize][k] += f[k];
                }
            }
        }
        n.iter()
            .map(|v| {
                let len = dot(*v, *v).sqrt();
                if len > 0.0 { v.map(|x| x / len) } else { [0.0; 3] }
            })
            .collect()
    }

    /// Reverses every triangle's winding (after a map that flips orientation).
    pub fn flip(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }
}

/// The unit cube [0, 1]³ as 12 outward-wound triangles (for tests).
#[cfg(test)]
pub(crate) fn unit_cube() -> Mesh {
    let vertices = (0..8).map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32]).collect();
    // Faces as quads (counter-clockwise from outside), split in two.
    let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    let triangles = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
    Mesh { vertices, triangles, ..Mesh::default() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_unit_cube_has_volume_one_area_six_and_no_open_edge() {
        let mut m = unit_cube();
        assert!((m.volume() - 1.0).abs() < 1e-12);
        assert!((m.area() - 6.0).abs() < 1e-12);
        assert_eq!(m.open_and_nonmanifold_edges(), (0, 0));
        // Corner (1, 1, 1) points out along the diagonal.
        let n = m.vertex_normals()[7];
        assert!(n.iter().all(|&v| v > 0.3), "{n:?}");
        m.flip();
        assert!((m.volume() + 1.0).abs() < 1e-12);
        m.triangles.pop();
        assert_eq!(m.open_and_nonmanifold_edges(), (3, 0));
    }
}
