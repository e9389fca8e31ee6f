//! PLY files (Turk 1994; the format MeshLab, Blender, CloudCompare and Open3D read), written
//! by `serde-ply` (the PLY serde crate of brush's author, maintained, tested against other
//! readers): `binary_little_endian 1.0`, vertices as `float x, y, z` (then `float nx, ny, nz`
//! and `uchar red, green, blue` where the mesh has them), faces as
//! `list uchar int vertex_indices`. The tests read the files back with Python's `plyfile`.

use serde::Serialize;
use serde_ply::{SerializeOptions, to_bytes};

use crate::export::error::ExportError;
use crate::export::mesh::Mesh;
use crate::export::point_cloud::PointCloud;

/// `[0, 1]` → `0 ..= 255`, rounded.
pub fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

#[derive(Serialize)]
struct Plain {
    x: f32,
    y: f32,
    z: f32,
}

#[derive(Serialize)]
struct Colored {
    x: f32,
    y: f32,
    z: f32,
    red: u8,
    green: u8,
    blue: u8,
}

#[derive(Serialize)]
struct Oriented {
    x: f32,
    y: f32,
    z: f32,
    nx: f32,
    ny: f32,
    nz: f32,
}

#[derive(Serialize)]
struct Full {
    x: f32,
    y: f32,
    z: f32,
    nx: f32,
    ny: f32,
    nz: f32,
    red: u8,
    green: u8,
    blue: u8,
}

#[derive(Serialize)]
struct Face {
    vertex_indices: Vec<i32>,
}

/// The file's elements: `vertex` and, for a mesh, `face` (serde-ply names elements by field).
#[derive(Serialize)]
struct File<V> {
    vertex: Vec<V>,
    #[serde(skip_serializing_if = "Option::is_none")]
    face: Option<Vec<Face>>,
}

fn options(comment: &str) -> SerializeOptions {
    // The header is ASCII (readers such as plyfile refuse anything else).
    let ascii = |line: &str| -> String {
        line.chars().map(|c| if c.is_ascii() && !c.is_ascii_control() { c } else { '?' }).collect()
    };
    SerializeOptions::binary_le().with_comments(comment.lines().map(ascii).collect())
}

fn bytes<V: Serialize>(vertex: Vec<V>, face: Option<Vec<Face>>, comment: &str) -> Result<Vec<u8>, ExportError> {
    to_bytes(&File { vertex, face }, options(comment)).map_err(|e| ExportError::Ply(e.to_string()))
}

/// `mesh` as a binary PLY file; `comment` lines go in the header.
pub fn mesh_ply(mesh: &Mesh, comment: &str) -> Result<Vec<u8>, ExportError> {
    let n = mesh.vertices.len();
    let (normals, colors) = (mesh.normals.len() == n && n > 0, mesh.colors.len() == n && n > 0);
    let faces = Some(mesh.triangles.iter().map(|t| Face { vertex_indices: t.map(|i| i as i32).to_vec() }).collect());
    let (p, v) = (&mesh.vertices, 0..n);
    match (normals, colors) {
        (true, true) => bytes(
            v.map(|i| {
                let (p, n, c) = (p[i], mesh.normals[i], mesh.colors[i].map(to_u8));
                Full { x: p[0], y: p[1], z: p[2], nx: n[0], ny: n[1], nz: n[2], red: c[0], green: c[1], blue: c[2] }
            })
            .collect(),
            faces,
            comment,
        ),
        (true, false) => bytes(
            v.map(|i| {
                let (p, n) = (p[i], mesh.normals[i]);
                Oriented { x: p[0], y: p[1], z: p[2], nx: n[0], ny: n[1], nz: n[2] }
            })
            .collect(),
            faces,
            comment,
        ),
        (false, true) => bytes(
            v.map(|i| {
                let (p, c) = (p[i], mesh.colors[i].map(to_u8));
                Colored { x: p[0], y: p[1], z: p[2], red: c[0], green: c[1], blue: c[2] }
            })
            .collect(),
            faces,
            comment,
        ),
        (false, false) => bytes(v.map(|i| Plain { x: p[i][0], y: p[i][1], z: p[i][2] }).collect(), faces, comment),
    }
}

/// `cloud` as a binary PLY file of coloured vertices.
pub fn points_ply(cloud: &PointCloud, comment: &str) -> Result<Vec<u8>, ExportError> {
    let vertex = cloud
        .points
        .iter()
        .zip(&cloud.colors)
        .map(|(p, c)| {
            let c = c.map(to_u8);
            Colored { x: p[0], y: p[1], z: p[2], red: c[0], green: c[1], blue: c[2] }
        })
        .collect();
    bytes(vertex, None, comment)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_triangle_is_a_header_and_packed_records() {
        let mesh = Mesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            triangles: vec![[0, 1, 2]],
            normals: Vec::new(),
            colors: vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.5]],
        };
        let bytes = mesh_ply(&mesh, "made by a test").expect("ply");
        assert!(
            mesh_ply(&mesh, "σ ≥ 1")
                .expect("ply")
                .starts_with(b"ply\nformat binary_little_endian 1.0\ncomment ? ? 1\n")
        );
        let text = String::from_utf8_lossy(&bytes);
        let end = text.find("end_header\n").expect("header") + "end_header\n".len();
        assert!(text.starts_with("ply\nformat binary_little_endian 1.0\ncomment made by a test\n"));
        assert!(text[..end].contains("element vertex 3\n") && text[..end].contains("element face 1\n"));
        assert!(!text[..end].contains("nx"));
        // 3 × (12 bytes + 3 colour bytes) + 1 + 3 × 4 bytes.
        assert_eq!(bytes.len() - end, 3 * 15 + 13);
        let body = &bytes[end..];
        assert_eq!(f32::from_le_bytes(body[15..19].try_into().expect("4 bytes")), 1.0);
        assert_eq!(&body[42..45], &[0, 0, 128]);
        assert_eq!(body[45], 3);
        assert_eq!(i32::from_le_bytes(body[54..58].try_into().expect("4 bytes")), 2);
    }
}
