//! Wavefront OBJ text: `v x y z [r g b]` (the vertex-colour extension MeshLab and Blender
//! read), `vn` normals where the mesh has them, and 1-based faces `f a//a b//b c//c`.

use std::fmt::Write;

use crate::export::mesh::Mesh;

/// `mesh` as OBJ text; `comment` lines become `#` lines at the top.
pub fn mesh_obj(mesh: &Mesh, comment: &str) -> String {
    let n = mesh.vertices.len();
    let (normals, colors) = (mesh.normals.len() == n && n > 0, mesh.colors.len() == n && n > 0);
    let mut out = String::new();
    for line in comment.lines() {
        let _ = writeln!(out, "# {line}");
    }
    for (i, v) in mesh.vertices.iter().enumerate() {
        let _ = write!(out, "v {} {} {}", v[0], v[1], v[2]);
        if colors {
            let c = mesh.colors[i];
            let _ = write!(out, " {:.4} {:.4} {:.4}", c[0], c[1], c[2]);
        }
        out.push('\n');
    }
    if normals {
        for v in &mesh.normals {
            let _ = writeln!(out, "vn {} {} {}", v[0], v[1], v[2]);
        }
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        if normals {
            let _ = writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}");
        } else {
            let _ = writeln!(out, "f {a} {b} {c}");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_are_one_based_and_colours_follow_the_position() {
        let mesh = Mesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.5, 0.0]],
            triangles: vec![[0, 1, 2]],
            normals: vec![[0.0, 0.0, 1.0]; 3],
            colors: vec![[1.0, 0.5, 0.0]; 3],
        };
        let text = mesh_obj(&mesh, "test");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "# test");
        assert_eq!(lines[3], "v 0 1.5 0 1.0000 0.5000 0.0000");
        assert_eq!(lines[4], "vn 0 0 1");
        assert_eq!(lines.last().copied(), Some("f 1//1 2//2 3//3"));
    }
}
