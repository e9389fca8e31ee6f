//! Scene normalisation for captures: where the cameras look, which way is up, how large the
//! framed region is. Pure geometry on camera centres and axes (OpenCV camera axes, `f64`).
//!
//! - **Up**: the mean of the cameras' up vectors (−y in OpenCV axes), as nerfstudio's
//!   `orientation_method = "up"`.
//! - **Centre**: the point nearest to every optical axis in the least-squares sense (as
//!   instant-ngp's `colmap2nerf.py` finds its "look-at" point), when the axes converge: the
//!   smallest eigenvalue of `Σ(I − dᵢdᵢᵀ)/n` must exceed [`CONVERGENCE`] and the point must lie
//!   in front of the cameras. Otherwise (forward-facing captures, whose axes are near parallel)
//!   the centre is the cameras' middle (the median per axis) moved along the mean viewing
//!   direction by the median depth of the sparse points. Cameras that look outward, one far
//!   camera and a model without points each take a stated fallback ([`FramingNote`]).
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

/// `|mean viewing direction|` below which the cameras look every way (outward from a
/// common centre, a panorama or a room) rather than towards something.
pub const OUTWARD: f64 = 0.3;
/// A camera farther than this many median camera distances from the centre is named.
pub const FAR_CAMERA: f64 = 10.0;

/// How [`frame_capture`] framed a capture that gave it less than it needs: the fallback
/// taken, for the loader's warnings.
#[derive(Debug, Clone, PartialEq)]
pub enum FramingNote {
    /// Parallel axes and no sparse points: the depth is a few camera spreads, a guess.
    DepthGuessed { depth: f64 },
    /// The cameras look outward: the centre is their middle (median per axis) and the radius the median
    /// sparse-point depth (the scene around them).
    Outward,
    /// These cameras (indices) are more than [`FAR_CAMERA`] median distances from the centre.
    FarCameras(Vec<usize>),
}

/// Frames a capture from its cameras and the depths of its sparse points (`point_depths`:
/// depths along the optical axes of every observation), with the fallbacks of
/// [`FramingNote`]. Refused (the reason) without cameras, or when the cameras look outward
/// and no sparse point says how far the scene is.
pub fn frame_capture(cameras: &[CameraAxes], point_depths: &[f64]) -> Result<(Framing, Vec<FramingNote>), String> {
    if cameras.is_empty() {
        return Err("no cameras to frame".into());
    }
    let sum = |f: &dyn Fn(&CameraAxes) -> [f64; 3]| {
        cameras.iter().fold([0.0; 3], |s, c| {
            let v = f(c);
            [s[0] + v[0], s[1] + v[1], s[2] + v[2]]
        })
    };
    let up = normalize(sum(&|c| c.up));
    let n = cameras.len() as f64;
    // The cameras' centre: the median per axis, so that one stray camera does not move it.
    let middle: [f64; 3] =
        std::array::from_fn(|k| median(cameras.iter().map(|c| c.centre[k]).collect()).unwrap_or(0.0));
    let point_depth = median(point_depths.iter().copied().filter(|d| *d > 0.0 && d.is_finite()).collect());
    let mut notes = Vec::new();
    let looking = length(sum(&|c| c.forward)) / n;
    let (focus, lambda) = nearest_to_axes(cameras);
    let in_front =
        |p: [f64; 3]| cameras.iter().filter(|c| dot(sub(p, c.centre), c.forward) > 0.0).count() as f64 >= 0.5 * n;
    let converging = lambda > CONVERGENCE && focus.is_some_and(in_front);
    let (centre, depths) = match focus.filter(|_| converging) {
        Some(p) => (p, cameras.iter().map(|c| length(sub(p, c.centre))).collect::<Vec<_>>()),
        None if looking < OUTWARD => {
            let Some(depth) = point_depth else {
                return Err(format!(
                    "the cameras look outward (their mean viewing direction has length {looking:.2} < {OUTWARD}) and \
                     the model has no sparse points: nothing says how far the scene is (keep the points: map again \
                     without filtering them, or set data.colmap.normalize = false and model.ngp.aabb)"
                ));
            };
            notes.push(FramingNote::Outward);
            (middle, vec![depth; cameras.len()])
        }
        None => {
            let forward = normalize(sum(&|c| c.forward));
            let depth = match point_depth {
                Some(d) => d,
                None => {
                    // Without points, a depth of a few camera spreads (the median distance
                    // from the middle, so one stray camera does not set it); no better guess.
                    let spread = median(cameras.iter().map(|c| length(sub(c.centre, middle))).collect()).unwrap_or(0.0);
                    let depth = (5.0 * spread).max(1e-3);
                    notes.push(FramingNote::DepthGuessed { depth });
                    depth
                }
            };
            ([0, 1, 2].map(|k| middle[k] + depth * forward[k]), vec![depth; cameras.len()])
        }
    };
    let radius = median(cameras.iter().zip(&depths).map(|(c, d)| d * c.tan_half_fov).collect())
        .filter(|r| r.is_finite() && *r > 0.0)
        .ok_or_else(|| "the cameras frame nothing (zero or undefined field of view or depth)".to_string())?;
    let distance: Vec<f64> = cameras.iter().map(|c| length(sub(c.centre, centre))).collect();
    let typical = median(distance.clone()).unwrap_or(0.0);
    let far: Vec<usize> = (0..cameras.len()).filter(|&i| distance[i] > FAR_CAMERA * typical.max(radius)).collect();
    if !far.is_empty() {
        notes.push(FramingNote::FarCameras(far));
    }
    Ok((Framing { centre, up, radius, converging }, notes))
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
        let (f, notes) = frame_capture(&cams, &[]).expect("framing");
        assert!(notes.is_empty(), "{notes:?}");
        assert!(f.converging);
        assert!(length(sub(f.centre, target)) < 1e-9, "{:?}", f.centre);
        // Every camera is √20 from the target and frames ±√20·0.5 there.
        assert!((f.radius - 20f64.sqrt() * 0.5).abs() < 1e-9, "{}", f.radius);
        assert!(f.up[2] > 0.99, "{:?}", f.up);
    }

    /// 12 cameras on a ring of radius 4 around `target`, 2 above it, looking at it.
    fn ring(target: [f64; 3]) -> Vec<CameraAxes> {
        (0..12)
            .map(|i| {
                let a = i as f64 * 0.5;
                looking_at([target[0] + 4.0 * a.cos(), target[1] + 4.0 * a.sin(), target[2] + 2.0], target)
            })
            .collect()
    }

    #[test]
    fn outward_cameras_frame_their_centre_from_the_points_or_are_refused() {
        // 12 cameras evenly round a circle of radius 4 about `centre`, each looking away from it.
        let centre = [1.0, -2.0, 0.5];
        let cams: Vec<CameraAxes> = (0..12)
            .map(|i| {
                let a = i as f64 * std::f64::consts::PI / 6.0;
                let out = [a.cos(), a.sin(), 0.0];
                looking_at(
                    [centre[0] + 4.0 * out[0], centre[1] + 4.0 * out[1], centre[2]],
                    [centre[0] + 8.0 * out[0], centre[1] + 8.0 * out[1], centre[2]],
                )
            })
            .collect();
        let (f, notes) = frame_capture(&cams, &[2.0, 8.0, 3.0]).expect("framed from the points");
        assert!(!f.converging && notes == vec![FramingNote::Outward], "{notes:?}");
        // The cameras' middle, and the median depth 3 times tan 0.5.
        assert!(length(sub(f.centre, centre)) < 1e-9 && (f.radius - 1.5).abs() < 1e-9, "{f:?}");
        let err = frame_capture(&cams, &[]).expect_err("no points: refused");
        assert!(err.contains("look outward") && err.contains("no sparse points"), "{err}");
    }

    #[test]
    fn one_far_camera_moves_nothing_and_is_named() {
        let target = [1.0, -2.0, 0.5];
        let mut cams = ring(target);
        let (want, _) = frame_capture(&cams, &[]).expect("framing");
        cams.push(looking_at([target[0] + 300.0, target[1], target[2] + 40.0], target));
        let (f, notes) = frame_capture(&cams, &[]).expect("framing");
        assert!(length(sub(f.centre, want.centre)) < 1e-6 * want.radius, "{:?} vs {:?}", f.centre, want.centre);
        assert!((f.radius - want.radius).abs() < 1e-9, "the median radius: {} vs {}", f.radius, want.radius);
        assert_eq!(notes, vec![FramingNote::FarCameras(vec![12])]);
        // Parallel cameras without points: the guessed depth is 5 median spreads, not set by
        // the stray camera.
        let mut row: Vec<CameraAxes> = (0..5)
            .map(|i| CameraAxes {
                centre: [i as f64 * 0.1 - 0.2, 0.0, 0.0],
                forward: [0.0, 1.0, 0.0],
                up: [0.0, 0.0, 1.0],
                tan_half_fov: 0.4,
            })
            .collect();
        row.push(CameraAxes { centre: [50.0, 0.0, 0.0], ..row[0] });
        let (_, notes) = frame_capture(&row, &[]).expect("framing");
        let guessed = notes.iter().find_map(|n| match n {
            FramingNote::DepthGuessed { depth } => Some(*depth),
            _ => None,
        });
        assert!(guessed.is_some_and(|d| d > 0.5 && d < 5.0), "{notes:?}");
    }

    #[test]
    fn cameras_that_frame_nothing_are_refused() {
        let cams = [CameraAxes { centre: [0.0; 3], forward: [0.0, 1.0, 0.0], up: [0.0, 0.0, 1.0], tan_half_fov: 0.0 }];
        assert!(frame_capture(&cams, &[2.0]).expect_err("zero field of view").contains("frame nothing"));
        assert_eq!(frame_capture(&[], &[]).expect_err("none"), "no cameras to frame");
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
        let (f, _) = frame_capture(&cams, &[3.0, 10.0, 6.0]).expect("framing");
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
