//! A COLMAP sparse model as its files hold it (`cameras`, `images`, `points3D`), before any
//! conversion: COLMAP's camera models, world-to-camera poses and sparse points.
//!
//! Reference: COLMAP's "Output format" documentation and `read_write_model.py`
//! (<https://colmap.github.io/format.html>).

use std::collections::BTreeMap;

/// COLMAP's camera models, by their id in the binary format and their name in the text format,
/// with their parameter counts. Only the first five are supported by the loader; the rest are
/// kept so that a model using them is refused by name rather than misread.
pub const CAMERA_MODELS: [(i32, &str, usize); 11] = [
    (0, "SIMPLE_PINHOLE", 3),
    (1, "PINHOLE", 4),
    (2, "SIMPLE_RADIAL", 4),
    (3, "RADIAL", 5),
    (4, "OPENCV", 8),
    (5, "OPENCV_FISHEYE", 8),
    (6, "FULL_OPENCV", 12),
    (7, "FOV", 5),
    (8, "SIMPLE_RADIAL_FISHEYE", 4),
    (9, "RADIAL_FISHEYE", 5),
    (10, "THIN_PRISM_FISHEYE", 12),
];

/// One of [`CAMERA_MODELS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CameraModel {
    pub id: i32,
    pub name: &'static str,
    pub num_params: usize,
}

impl CameraModel {
    /// The model with binary id `id`.
    pub fn from_id(id: i32) -> Option<Self> {
        CAMERA_MODELS.iter().find(|m| m.0 == id).map(|&(id, name, num_params)| Self { id, name, num_params })
    }

    /// The model named `name` (COLMAP's upper-case spelling).
    pub fn from_name(name: &str) -> Option<Self> {
        CAMERA_MODELS.iter().find(|m| m.1 == name).map(|&(id, name, num_params)| Self { id, name, num_params })
    }

    /// The models the loader converts to rays: pinhole, and radial-tangential distortion.
    pub fn is_supported(self) -> bool {
        self.id <= 4
    }
}

/// `cameras.{txt,bin}`: one entry.
#[derive(Debug, Clone, PartialEq)]
pub struct ColmapCamera {
    pub id: u32,
    pub model: CameraModel,
    pub width: u64,
    pub height: u64,
    /// The model's parameters in COLMAP's order (`f cx cy`, `fx fy cx cy`, ..., see the loader).
    pub params: Vec<f64>,
}

/// `images.{txt,bin}`: one registered image.
#[derive(Debug, Clone, PartialEq)]
pub struct ColmapImage {
    pub id: u32,
    /// World-to-camera rotation as a unit quaternion `(w, x, y, z)`.
    pub qvec: [f64; 4],
    /// World-to-camera translation: `x_cam = R(q)·X + t` in OpenCV axes (x right, y down,
    /// z forward).
    pub tvec: [f64; 3],
    pub camera_id: u32,
    /// The image file, relative to the image folder.
    pub name: String,
    /// Keypoints `(x, y)` in pixels (the top-left pixel's centre is `(0.5, 0.5)`) and the
    /// point they observe (−1 for none).
    pub points2d: Vec<([f64; 2], i64)>,
}

/// `points3D.{txt,bin}`: one triangulated point.
#[derive(Debug, Clone, PartialEq)]
pub struct ColmapPoint {
    pub id: u64,
    pub xyz: [f64; 3],
    pub rgb: [u8; 3],
    pub error: f64,
    /// `(image id, index into that image's points2d)`.
    pub track: Vec<(u32, u32)>,
}

/// A whole sparse model.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ColmapModel {
    pub cameras: BTreeMap<u32, ColmapCamera>,
    pub images: Vec<ColmapImage>,
    pub points: Vec<ColmapPoint>,
}

/// The rotation matrix of a unit quaternion `(w, x, y, z)` (normalised first), row-major.
/// A quaternion whose squared norm overflows (entries of 1e200) is scaled by its largest entry
/// before it is normalised, so it is the rotation it names, not the identity.
pub fn quaternion_to_matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = if n.is_finite() && n > 0.0 {
        q.map(|v| v / n)
    } else {
        let m = q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let s = q.map(|v| v / m);
        let n = s.iter().map(|v| v * v).sum::<f64>().sqrt();
        s.map(|v| v / n)
    };
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// The unit quaternion `(w, x, y, z)`, `w ≥ 0`, of a rotation matrix (Shepperd's method).
pub fn matrix_to_quaternion(r: [[f64; 3]; 3]) -> [f64; 4] {
    let trace = r[0][0] + r[1][1] + r[2][2];
    let q = if trace > 0.0 {
        let s = 2.0 * (trace + 1.0).sqrt();
        [0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = 2.0 * (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt();
        [(r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s]
    } else if r[1][1] > r[2][2] {
        let s = 2.0 * (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt();
        [(r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s]
    } else {
        let s = 2.0 * (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt();
        [(r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s]
    };
    if q[0] < 0.0 { q.map(|v| -v) } else { q }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_of_a_quarter_turn_about_z_maps_x_to_y() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let r = quaternion_to_matrix([h, 0.0, 0.0, h]);
        // R·(1, 0, 0) = (0, 1, 0): the first column.
        assert!((r[0][0]).abs() < 1e-12 && (r[1][0] - 1.0).abs() < 1e-12 && r[2][0].abs() < 1e-12);
        let back = matrix_to_quaternion(r);
        assert!(back.iter().zip([h, 0.0, 0.0, h]).all(|(a, b)| (a - b).abs() < 1e-12), "{back:?}");
    }

    #[test]
    fn matrix_to_quaternion_inverts_quaternion_to_matrix_on_every_branch() {
        // Rotations by π−ε about each axis exercise the three non-trace branches.
        for q in [[0.9f64, 0.1, -0.3, 0.2], [0.01, 0.99, 0.1, 0.0], [0.02, 0.1, 0.98, -0.1], [0.0, 0.0, 0.1, 0.99]] {
            let r = quaternion_to_matrix(q);
            let back = quaternion_to_matrix(matrix_to_quaternion(r));
            for i in 0..3 {
                for j in 0..3 {
                    assert!((r[i][j] - back[i][j]).abs() < 1e-12, "{q:?}");
                }
            }
        }
    }

    #[test]
    fn a_huge_quaternion_is_the_rotation_it_names() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let quarter = quaternion_to_matrix([h, 0.0, 0.0, h]);
        let huge = quaternion_to_matrix([1e200, 0.0, 0.0, 1e200]);
        for (a, b) in quarter.iter().flatten().zip(huge.iter().flatten()) {
            assert!((a - b).abs() < 1e-12, "{huge:?} against {quarter:?}");
        }
        assert!((huge[1][0] - 1.0).abs() < 1e-12, "x goes to y, not to itself");
    }

    #[test]
    fn model_names_and_ids_agree() {
        for (id, name, n) in CAMERA_MODELS {
            assert_eq!(CameraModel::from_id(id), CameraModel::from_name(name));
            assert_eq!(CameraModel::from_id(id).map(|m| m.num_params), Some(n));
        }
        assert_eq!(CameraModel::from_name("OPENCV").map(CameraModel::is_supported), Some(true));
        assert_eq!(CameraModel::from_name("OPENCV_FISHEYE").map(CameraModel::is_supported), Some(false));
        assert!(CameraModel::from_id(42).is_none());
    }
}
