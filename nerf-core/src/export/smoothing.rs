//! Laplacian mesh smoothing without shrinkage: Taubin's λ|μ filter (Taubin 1995, "A signal
//! processing approach to fair surface design"). Each iteration moves every vertex by
//! `λ·L(v)` and then by `μ·L(v)` with `μ < −λ`, where `L(v)` is the mean of its neighbours
//! minus `v` (the umbrella operator). Plain Laplacian steps alone shrink a closed surface; the
//! second, negative step undoes the shrinking while the pair still damps high frequencies
//! (the staircase a lattice leaves).

use crate::export::mesh::Mesh;

/// λ of [`taubin`] (the smoothing step).
pub const LAMBDA: f32 = 0.5;
/// μ of [`taubin`] (the inflating step): pass band `k_PB = 1/λ + 1/μ ≈ 0.11`.
pub const MU: f32 = -0.53;

fn neighbours(mesh: &Mesh) -> Vec<Vec<u32>> {
    let mut n: Vec<Vec<u32>> = vec![Vec::new(); mesh.vertices.len()];
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            n[a as usize].push(b);
            n[b as usize].push(a);
        }
    }
    for list in &mut n {
        list.sort_unstable();
        list.dedup();
    }
    n
}

fn step(vertices: &mut [[f32; 3]], neighbours: &[Vec<u32>], factor: f32) {
    let moved: Vec<[f32; 3]> = vertices
        .iter()
        .zip(neighbours)
        .map(|(v, n)| {
            if n.is_empty() {
                return *v;
            }
            let mut mean = [0.0f32; 3];
            for &j in n {
                for k in 0..3 {
                    mean[k] += vertices[j as usize][k] / n.len() as f32;
                }
            }
            [0, 1, 2].map(|k| v[k] + factor * (mean[k] - v[k]))
        })
        .collect();
    vertices.copy_from_slice(&moved);
}

/// `iterations` λ|μ passes over `mesh`'s vertices (the triangles are kept).
pub fn taubin(mesh: &mut Mesh, iterations: usize) {
    let n = neighbours(mesh);
    for _ in 0..iterations {
        step(&mut mesh.vertices, &n, LAMBDA);
        step(&mut mesh.vertices, &n, MU);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::lattice::Lattice;
    use crate::export::marching_tetrahedra::extract;
    use nerf_data::Aabb;

    fn radius_spread(m: &Mesh) -> (f64, f64) {
        let r: Vec<f64> =
            m.vertices.iter().map(|v| f64::from(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).collect();
        let mean = r.iter().sum::<f64>() / r.len() as f64;
        let var = r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / r.len() as f64;
        (mean, var.sqrt())
    }

    /// Mean length of the umbrella vector `mean(neighbours) − v`: the high frequencies.
    fn roughness(m: &Mesh) -> f64 {
        let n = neighbours(m);
        let total: f64 = m
            .vertices
            .iter()
            .zip(&n)
            .map(|(v, list)| {
                let mut d = [0.0f64; 3];
                for &j in list {
                    for k in 0..3 {
                        d[k] += f64::from(m.vertices[j as usize][k] - v[k]) / list.len() as f64;
                    }
                }
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
            .sum();
        total / m.vertices.len() as f64
    }

    #[test]
    fn smoothing_a_staircase_sphere_reduces_its_roughness_and_keeps_its_size() {
        // A binary ball (inside 1, outside 0, threshold 0.5) meshes as a staircase: vertices
        // sit mid-edge, up to half a cell off the sphere. The oracle is the sphere itself.
        let l = Lattice::over(Aabb::cube(1.0), 24).expect("lattice");
        let r = 0.6f32;
        let (mut m, _) = extract(&l, 0.5, |p| {
            p.chunks_exact(3).map(|q| if q[0] * q[0] + q[1] * q[1] + q[2] * q[2] < r * r { 1.0 } else { 0.0 }).collect()
        });
        let (mean0, spread0) = radius_spread(&m);
        let rough0 = roughness(&m);
        let volume0 = m.volume();
        taubin(&mut m, 10);
        let (mean1, spread1) = radius_spread(&m);
        // Measured: roughness 0.0151 -> 0.0058, radius spread 0.0241 -> 0.0183.
        let rough1 = roughness(&m);
        assert!(rough1 < 0.5 * rough0, "roughness {rough0} -> {rough1}");
        assert!(spread1 < 0.9 * spread0, "radius spread {spread0} -> {spread1}");
        assert!((mean1 - mean0).abs() < 0.01 * f64::from(r), "mean radius {mean0} -> {mean1}");
        assert!((m.volume() - volume0).abs() / volume0 < 0.03, "volume {volume0} -> {}", m.volume());
        // Plain Laplacian steps (μ = 0) shrink it: the reason for the μ step.
        let (mut plain, _) = extract(&l, 0.5, |p| {
            p.chunks_exact(3).map(|q| if q[0] * q[0] + q[1] * q[1] + q[2] * q[2] < r * r { 1.0 } else { 0.0 }).collect()
        });
        let n = neighbours(&plain);
        for _ in 0..20 {
            step(&mut plain.vertices, &n, LAMBDA);
        }
        // Measured: mean radius 0.5989 -> 0.5992 (Taubin, 10) and 0.5817 (plain, 20).
        let shrunk = radius_spread(&plain).0;
        assert!(shrunk < mean1 - 0.01, "{shrunk} vs {mean1}");
    }
}
