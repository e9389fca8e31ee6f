//! Connected components of a mesh (triangles joined through shared vertices), and keeping
//! the largest: floaters (small blobs of density a fit leaves in empty space) are separate
//! components, so `--largest 1` keeps the object alone.

use crate::export::mesh::Mesh;

fn find(parent: &mut [u32], mut v: u32) -> u32 {
    while parent[v as usize] != v {
        let up = parent[parent[v as usize] as usize];
        parent[v as usize] = up;
        v = up;
    }
    v
}

/// The component of each triangle (labels `0 .. count`, largest first by triangle count,
/// ties by first triangle) and `count`.
pub fn components(mesh: &Mesh) -> (Vec<usize>, usize) {
    let mut parent: Vec<u32> = (0..mesh.vertices.len() as u32).collect();
    for t in &mesh.triangles {
        for k in 1..3 {
            let (a, b) = (find(&mut parent, t[0]), find(&mut parent, t[k]));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    let roots: Vec<u32> = mesh.triangles.iter().map(|t| find(&mut parent, t[0])).collect();
    let mut sizes: std::collections::HashMap<u32, (usize, usize)> = std::collections::HashMap::new();
    for (i, r) in roots.iter().enumerate() {
        sizes.entry(*r).or_insert((0, i)).0 += 1;
    }
    let mut order: Vec<(u32, (usize, usize))> = sizes.into_iter().collect();
    order.sort_by(|a, b| b.1.0.cmp(&a.1.0).then(a.1.1.cmp(&b.1.1)));
    let label: std::collections::HashMap<u32, usize> = order.iter().enumerate().map(|(l, (r, _))| (*r, l)).collect();
    (roots.iter().map(|r| label[r]).collect(), order.len())
}

/// The `keep` largest components (by triangle count) of `mesh`, unused vertices dropped;
/// normals and colours follow their vertices. Also returns how many components there were.
pub fn keep_largest(mesh: &Mesh, keep: usize) -> (Mesh, usize) {
    let (labels, count) = components(mesh);
    let mut remap = vec![u32::MAX; mesh.vertices.len()];
    let mut out = Mesh::default();
    for (t, &l) in mesh.triangles.iter().zip(&labels) {
        if l >= keep {
            continue;
        }
        let t = t.map(|v| {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = out.vertices.len() as u32;
                out.vertices.push(mesh.vertices[v as usize]);
                if let Some(n) = mesh.normals.get(v as usize) {
                    out.normals.push(*n);
                }
                if let Some(c) = mesh.colors.get(v as usize) {
                    out.colors.push(*c);
                }
            }
            remap[v as usize]
        });
        out.triangles.push(t);
    }
    (out, count)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra(offset: f32, scale: f32, base: u32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let v = vec![[offset, 0.0, 0.0], [offset + scale, 0.0, 0.0], [offset, scale, 0.0], [offset, 0.0, scale]];
        let t = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]].into_iter().map(|t: [u32; 3]| t.map(|i| i + base));
        (v, t.collect())
    }

    #[test]
    fn keeps_the_largest_blobs_and_drops_their_vertices_only() {
        // Three closed tetrahedra; the second is subdivided (more triangles) so it ranks first.
        let mut m = Mesh::default();
        for (k, (offset, scale)) in [(0.0, 1.0), (5.0, 2.0), (10.0, 0.5)].into_iter().enumerate() {
            let (v, t) = tetra(offset, scale, (k * 4) as u32);
            m.vertices.extend(v);
            m.triangles.extend(t);
        }
        // Split one face of the second tetrahedron in three around a new centre vertex.
        let c = m.vertices.len() as u32;
        m.vertices.push([5.5, 0.5, 0.5]);
        let [a, b, d] = m.triangles[7];
        m.triangles[7] = [a, b, c];
        m.triangles.extend([[b, d, c], [d, a, c]]);
        let (labels, count) = components(&m);
        assert_eq!(count, 3);
        assert!(labels[4..8].iter().chain(&labels[12..]).all(|&l| l == 0), "{labels:?}");
        let (one, found) = keep_largest(&m, 1);
        assert_eq!((found, one.triangles.len(), one.vertices.len()), (3, 6, 5));
        assert!(one.vertices.iter().all(|v| v[0] >= 5.0 && v[0] <= 7.0));
        assert_eq!(one.open_and_nonmanifold_edges(), (0, 0));
        let (two, _) = keep_largest(&m, 2);
        assert_eq!(two.triangles.len(), 10);
        let (all, _) = keep_largest(&m, 9);
        assert_eq!(all.triangles.len(), m.triangles.len());
        assert!((all.volume() - m.volume()).abs() < 1e-9);
    }
}
