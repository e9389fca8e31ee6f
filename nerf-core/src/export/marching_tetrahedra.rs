//! Isosurface extraction: marching tetrahedra (Doi & Koide 1991; Treece et al. 1999) on a
//! lattice, each cube split into six tetrahedra around its main diagonal (Kuhn's split).
//!
//! Why tetrahedra rather than the 256-case cube table of marching cubes (Lorensen & Cline
//! 1987): inside one tetrahedron the linear interpolant of the corner densities has a planar
//! level set, so there are only three cases (no triangle, one triangle, a quad) and no
//! ambiguous face; neighbouring cubes split every shared face along the same diagonal, so the
//! surface is closed wherever it does not leave the lattice, with no table to trust. It gives
//! about twice the triangles of marching cubes for the same lattice.
//!
//! A lattice point is inside where its density is above the threshold (`σ > τ`, NaN outside).
//! A crossed edge `a → b` gets one vertex, at `a + (τ − σ_a)/(σ_b − σ_a)·(b − a)`, shared by
//! every triangle that uses the edge. The densities are read one `z` slice at a time (two
//! slices in memory), so memory is the slices and the mesh.

use std::collections::HashMap;

use nerf_data::vector::{cross, dot, sub};

use crate::export::lattice::Lattice;
use crate::export::mesh::Mesh;

/// The six tetrahedra of a cube, as corner indices `x + 2y + 4z`: for every order of the axes
/// `(a, b, c)`, the path `0 → e_a → e_a + e_b → 7`.
const TETRAHEDRA: [[usize; 4]; 6] =
    [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]];

/// What a lattice held, for the caller's report and errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatticeStats {
    pub smallest: f32,
    pub largest: f32,
    /// Lattice points above the threshold.
    pub inside: usize,
    pub points: usize,
}

struct Builder {
    threshold: f32,
    mesh: Mesh,
    /// Vertex of each crossed edge, keyed by its two lattice point ids (smaller first).
    edges: HashMap<u64, u32>,
}

impl Builder {
    fn vertex(&mut self, (ia, pa, va): (u32, [f32; 3], f32), (ib, pb, vb): (u32, [f32; 3], f32)) -> u32 {
        // Interpolate from the smaller id so that the vertex does not depend on the visit order.
        let ((ia, pa, va), (ib, pb, vb)) =
            if ia < ib { ((ia, pa, va), (ib, pb, vb)) } else { ((ib, pb, vb), (ia, pa, va)) };
        let key = (u64::from(ia) << 32) | u64::from(ib);
        let next = self.mesh.vertices.len() as u32;
        *self.edges.entry(key).or_insert_with(|| {
            let s = ((self.threshold - va) / (vb - va)).clamp(0.0, 1.0);
            self.mesh.vertices.push([0, 1, 2].map(|k| pa[k] + s * (pb[k] - pa[k])));
            next
        })
    }

    /// Emits the surface inside one tetrahedron, wound so that normals point from the inside
    /// corners to the outside ones.
    fn tetrahedron(&mut self, corners: [(u32, [f32; 3], f32); 4]) {
        let inside: Vec<usize> = (0..4).filter(|&i| corners[i].2 > self.threshold).collect();
        let outside: Vec<usize> = (0..4).filter(|&i| !(corners[i].2 > self.threshold)).collect();
        let mean = |set: &[usize]| {
            let mut m = [0.0f32; 3];
            for &i in set {
                for k in 0..3 {
                    m[k] += corners[i].1[k] / set.len() as f32;
                }
            }
            m
        };
        let outward = sub(mean(&outside), mean(&inside));
        let ring: Vec<(usize, usize)> = match (inside.len(), outside.len()) {
            (1, 3) => outside.iter().map(|&o| (inside[0], o)).collect(),
            (3, 1) => inside.iter().map(|&i| (i, outside[0])).collect(),
            // Consecutive edges share a corner, so the four form the quad's boundary in order.
            (2, 2) => {
                vec![(inside[0], outside[0]), (inside[0], outside[1]), (inside[1], outside[1]), (inside[1], outside[0])]
            }
            _ => return,
        };
        let ids: Vec<u32> = ring.iter().map(|&(i, o)| self.vertex(corners[i], corners[o])).collect();
        let p = |k: usize| self.mesh.vertices[ids[k] as usize];
        let normal = if ids.len() == 3 {
            cross(sub(p(1), p(0)), sub(p(2), p(0)))
        } else {
            cross(sub(p(2), p(0)), sub(p(3), p(1)))
        };
        let ids: Vec<u32> = if dot(normal, outward) < 0.0 { ids.into_iter().rev().collect() } else { ids };
        self.mesh.triangles.push([ids[0], ids[1], ids[2]]);
        if ids.len() == 4 {
            self.mesh.triangles.push([ids[0], ids[2], ids[3]]);
        }
    }
}

/// The surface `σ = threshold` of `density` on `lattice`. `density` is called once per `z`
/// slice with that slice's points (`[n · 3]`, `x` fastest) and returns their densities.
pub fn extract(lattice: &Lattice, threshold: f32, mut density: impl FnMut(&[f32]) -> Vec<f32>) -> (Mesh, LatticeStats) {
    let [nx, ny, nz] = lattice.points();
    let per_slice = nx * ny;
    let slice = |k: usize, density: &mut dyn FnMut(&[f32]) -> Vec<f32>| -> Vec<f32> {
        let mut points = Vec::with_capacity(per_slice * 3);
        for j in 0..ny {
            for i in 0..nx {
                points.extend_from_slice(&lattice.point(i, j, k));
            }
        }
        let mut v = density(&points);
        v.resize(per_slice, f32::NAN);
        v
    };
    let mut stats = LatticeStats { smallest: f32::INFINITY, largest: f32::NEG_INFINITY, inside: 0, points: 0 };
    let mut count = |v: &[f32]| {
        for &x in v.iter().filter(|x| x.is_finite()) {
            stats.smallest = stats.smallest.min(x);
            stats.largest = stats.largest.max(x);
        }
        stats.inside += v.iter().filter(|&&x| x > threshold).count();
        stats.points += v.len();
    };
    let mut builder = Builder { threshold, mesh: Mesh::default(), edges: HashMap::new() };
    let mut below = slice(0, &mut density);
    count(&below);
    for k in 0..nz - 1 {
        let above = slice(k + 1, &mut density);
        count(&above);
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let corner = |c: usize| {
                    let (di, dj, dk) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
                    let (ii, jj) = (i + di, j + dj);
                    let v = if dk == 0 { below[jj * nx + ii] } else { above[jj * nx + ii] };
                    let id = ((k + dk) * per_slice + jj * nx + ii) as u32;
                    (id, lattice.point(ii, jj, k + dk), v)
                };
                let cube: [(u32, [f32; 3], f32); 8] = std::array::from_fn(corner);
                let (any_in, any_out) = (cube.iter().any(|c| c.2 > threshold), cube.iter().any(|c| !(c.2 > threshold)));
                if !(any_in && any_out) {
                    continue;
                }
                for t in TETRAHEDRA {
                    builder.tetrahedron(t.map(|c| cube[c]));
                }
            }
        }
        // Edges between slices k and k + 1 are done; only those inside slice k + 1 recur.
        let first_above = ((k + 1) * per_slice) as u64;
        builder.edges.retain(|key, _| (key >> 32) >= first_above);
        below = above;
    }
    (builder.mesh, stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nerf_data::Aabb;

    fn ball(points: &[f32], r: f32) -> Vec<f32> {
        points.chunks_exact(3).map(|p| r - (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).collect()
    }

    #[test]
    fn the_six_tetrahedra_fill_the_cube_once() {
        // Each has volume 1/6 of the unit cube and together they use every corner.
        let corner = |c: usize| [(c & 1) as f32, ((c >> 1) & 1) as f32, ((c >> 2) & 1) as f32];
        for t in TETRAHEDRA {
            let [a, b, c, d] = t.map(corner);
            let v = dot(sub(b, a), cross(sub(c, a), sub(d, a))).abs() / 6.0;
            assert!((v - 1.0 / 6.0).abs() < 1e-7, "{t:?}");
        }
    }

    #[test]
    fn a_signed_distance_ball_gives_a_closed_outward_sphere_within_a_cell() {
        // The oracle: the level set of `r − |p|` is the sphere of radius r.
        let l = Lattice::over(Aabb::cube(1.0), 32).expect("lattice");
        let r = 0.7;
        let (mesh, stats) = extract(&l, 0.0, |p| ball(p, r));
        assert_eq!(stats.points, 33 * 33 * 33);
        assert_eq!(mesh.open_and_nonmanifold_edges(), (0, 0));
        let worst = mesh.vertices.iter().map(|v| (dot(*v, *v).sqrt() - r).abs()).fold(0.0f32, f32::max);
        // Linear interpolation of an exact distance: far better than a cell (0.0625).
        assert!(worst < 0.01, "worst radius error {worst}");
        let want = 4.0 / 3.0 * std::f64::consts::PI * f64::from(r).powi(3);
        assert!((mesh.volume() - want).abs() / want < 0.01, "volume {} vs {want}", mesh.volume());
        // Every vertex normal points away from the centre.
        let normals = mesh.vertex_normals();
        assert!(mesh.vertices.iter().zip(&normals).all(|(v, n)| dot(*v, *n) > 0.0));
    }

    #[test]
    fn nothing_crosses_gives_an_empty_mesh_and_the_range() {
        let l = Lattice::over(Aabb::cube(1.0), 8).expect("lattice");
        let (mesh, stats) = extract(&l, 5.0, |p| ball(p, 0.5));
        assert!(mesh.triangles.is_empty() && mesh.vertices.is_empty());
        assert_eq!(stats.inside, 0);
        assert!((stats.largest - 0.5).abs() < 1e-6 && stats.smallest < -1.0);
    }
}
