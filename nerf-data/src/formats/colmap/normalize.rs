//! Scene normalisation for captures: where the cameras look, which way is up, how large the
//! framed region is. Pure geometry on camera centres and axes (OpenCV camera axes, `f64`).
//!
//! - **Up**: the mean of the cameras' up vectors (−y in OpenCV axes), as nerfstudio's
//!   `orientation_method = "up"`.
//! - **Centre**: the point nearest to every optical axis in the least-squares sense (as
//!   instant-ngp's `colmap2nerf.py` finds its "look-at" point), when the axes converge: the
//!   smallest eigenvalue of `Σ(I − dᵢdᵢᵀ)/n` must exceed [`CONVERGENCE`] and the point must lie
//!   in front of the cameras. Otherwise (forward-facing captures, whose axes are near parallel)
//!   the centre is the mean camera centre moved along the mean viewing direction by the median
//!   depth of the sparse points.
//! - **Radius**: the half-size of what the cameras frame at the centre's depth, the median of
//!   `depthᵢ · tan(half field of view)ᵢ` (the larger of the two half-angles).
//!
//! A normalised world puts the centre at the origin, up along +z (the Blender convention) and
//! the framed region in `[−1, 1]³`.

use crate::vector::{cross, dot, length, normalize, sub};

/// The smallest eigenvalue of `Σ(I − dᵢdᵢᵀ)/n` below which optical axes count as parallel:
/// `sin²` of about 6° of spread between viewing directions.
pub const CONVERGENCE: f64 = 0.01;

/// One camera as normalisation sees it.
#[derive(Debug, Clone, Copy)]
pub struct CameraAxes {
    pub centre: [f64; 3],
    /// Unit viewing direction (OpenCV +z).
    pub forward: [f64; 3],
    /// Unit up direction (OpenCV −y).
    pub up: [f64; 3],
    /// `tan` of the larger half field of view.
    pub tan_half_fov: f64,
}

/// What normalisation found (in the model's own coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Framing {
    pub centre: [f64; 3],
    pub up: [f64; 3],
    pub radius: f64,
    /// Whether the optical axes converge (an object capture) rather than run parallel.
    pub converging: bool,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// The smallest eigenvalue of a symmetric 3×3 matrix (closed form, trigonometric).
pub fn smallest_eigenvalue(a: [[f64; 3]; 3]) -> f64 {
    let p1 = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    if p1 < 1e-30 {
        return a[0][0].min(a[1][1]).min(a[2][2]);
    }
    let p2 = (a[0][0] - q).powi(2) + (a[1][1] - q).powi(2) + (a[2][2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let b = [0, 1, 2].map(|i| [0, 1, 2].map(|j| (a[i][j] - if i == j { q } else { 0.0 }) / p));
    let det = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
        + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
    let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()
}

fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = dot(a[0], cross(a[1], a[2]));
    if det.abs() < 1e-300 {
        return None;
    }
    // Cramer's rule with the rows of a symmetric matrix.
    let col = |k: usize| [a[0][k], a[1][k], a[2][k]];
    let replace = |k: usize| {
        let mut c = [col(0), col(1), col(2)];
        c[k] = b;
        dot(c[0], cross(c[1], c[2]))
    };
    Some([replace(0) / det, replace(1) / det, replace(2) / det])
}

/// The point nearest to every axis, and the smallest eigenvalue of `Σ(I − ddᵀ)/n`.
pub fn nearest_to_axes(cameras: &[CameraAxes]) -> (Option<[f64; 3]>, f64) {
    let mut a = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for c in cameras {
        let d = c.forward;
        let m = [0, 1, 2].map(|i| [0, 1, 2].map(|j| f64::from(u8::from(i == j)) - d[i] * d[j]));
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += m[i][j];
                b[i] += m[i][j] * c.centre[j];
            }
        }
    }
    let n = cameras.len().max(1) as f64;
    let lambda = smallest_eigenvalue(a.map(|r| r.map(|v| v / n)));
    (solve3(a, b), lambda)
}

/// Frames a capture from its cameras and, for parallel axes, the depths of its sparse points
/// (`point_depths`: depths along the optical axes of every observation). `None` when there
/// are no cameras.
pub fn frame_capture(cameras: &[CameraAxes], point_depths: &[f64]) -> Option<Framing> {
    if cameras.is_empty() {
        return None;
    }
    let sum = |f: &dyn Fn(&CameraAxes) -> [f64; 3]| {
        cameras.iter().fold([0.0; 3], |s, c| {
            let v = f(c);
            [s[0] + v[0], s[1] + v[1], s[2] + v[2]]
        })
    };
    let up = normalize(sum(&|c| c.up));
    let n = cameras.len() as f64;
    let (focus, lambda) = nearest_to_axes(cameras);
    let in_front =
        |p: [f64; 3]| cameras.iter().filter(|c| dot(sub(p, c.centre), c.forward) > 0.0).count() as f64 >= 0.5 * n;
    let converging = lambda > CONVERGENCE && focus.is_some_and(in_front);
    let (centre, depths) = match focus.filter(|_| converging) {
        Some(p) => (p, cameras.iter().map(|c| length(sub(p, c.centre))).collect::<Vec<_>>()),
        None => {
            let mean = sum(&|c| c.centre).map(|v| v / n);
            let forward = normalize(sum(&|c| c.forward));
            // Without points, a depth of a few camera spreads (no better guess exists).
            let spread = cameras.iter().map(|c| length(sub(c.centre, mean))).fold(0.0, f64::max);
            let depth =
                median(point_depths.iter().copied().filter(|d| *d > 0.0).collect()).unwrap_or((5.0 * spread).max(1e-3));
            ([0, 1, 2].map(|k| mean[k] + depth * forward[k]), vec![depth; cameras.len()])
        }
    };
    let radius = median(cameras.iter().zip(&depths).map(|(c, d)| d * c.tan_half_fov).collect())?;
    Some(Framing { centre, up, radius: radius.max(1e-9), converging })
}

/// The rotation taking `up` to +z by the shortest arc (row-major).
pub fn rotation_to_z(up: [f64; 3]) -> [[f64; 3]; 3] {
    let u = normalize(up);
    let c = u[2];
    if c < -1.0 + 1e-12 {
        return [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
    }
    // Rodrigues: R = I + [v]× + [v]×²/(1 + c), v = u × z.
    let v = cross(u, [0.0, 0.0, 1.0]);
    let k = [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]];
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let k2: f64 = (0..3).map(|m| k[i][m] * k[m][j]).sum();
            r[i][j] = f64::from(u8::from(i == j)) + k[i][j] + k2 / (1.0 + c);
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn looking_at(centre: [f64; 3], target: [f64; 3]) -> CameraAxes {
        let forward = normalize(sub(target, centre));
        let right = normalize(cross(forward, [0.0, 0.0, 1.0]));
        CameraAxes { centre, forward, up: cross(right, forward), tan_half_fov: 0.5 }
    }

    #[test]
    fn cameras_on_a_ring_frame_the_point_they_look_at() {
        let target = [1.0, -2.0, 0.5];
        let cams: Vec<CameraAxes> = (0..12)
            .map(|i| {
                let a = i as f64 * 0.5;
                looking_at([target[0] + 4.0 * a.cos(), target[1] + 4.0 * a.sin(), target[2] + 2.0], target)
            })
            .collect();
        let f = frame_capture(&cams, &[]).expect("framing");
        assert!(f.converging);
        assert!(length(sub(f.centre, target)) < 1e-9, "{:?}", f.centre);
        // Every camera is √20 from the target and frames ±√20·0.5 there.
        assert!((f.radius - 20f64.sqrt() * 0.5).abs() < 1e-9, "{}", f.radius);
        assert!(f.up[2] > 0.99, "{:?}", f.up);
    }

    #[test]
    fn parallel_cameras_use_the_median_point_depth() {
        let cams: Vec<CameraAxes> = (0..5)
            .map(|i| CameraAxes {
                centre: [i as f64 * 0.1, 0.0, 0.0],
                forward: [0.0, 1.0, 0.0],
                up: [0.0, 0.0, 1.0],
                tan_half_fov: 0.4,
            })
            .collect();
        let f = frame_capture(&cams, &[3.0, 10.0, 6.0]).expect("framing");
        assert!(!f.converging);
        assert!(length(sub(f.centre, [0.2, 6.0, 0.0])) < 1e-9, "{:?}", f.centre);
        assert!((f.radius - 2.4).abs() < 1e-9);
    }

    #[test]
    fn smallest_eigenvalue_of_a_diagonal_and_of_a_rotated_matrix() {
        assert!((smallest_eigenvalue([[3.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]) - 1.0).abs() < 1e-12);
        // [[2, 1, 0], [1, 2, 0], [0, 0, 5]] has eigenvalues 1, 3, 5.
        assert!((smallest_eigenvalue([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 5.0]]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rotation_to_z_takes_up_to_z_and_is_a_rotation() {
        for up in [[0.0, 0.0, 1.0], [0.3, -0.4, 0.5], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [1e-7, 0.0, -1.0]] {
            let r = rotation_to_z(up);
            let u = normalize(up);
            let z = [0, 1, 2].map(|i| dot(r[i], u));
            assert!(length(sub(z, [0.0, 0.0, 1.0])) < 1e-6, "{up:?} -> {z:?}");
            let det = dot(r[0], cross(r[1], r[2]));
            assert!((det - 1.0).abs() < 1e-9);
        }
    }
}
