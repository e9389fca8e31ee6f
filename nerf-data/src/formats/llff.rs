//! LLFF forward-facing scenes: `poses_bounds.npy` (`N × 17` float64: a 3×5 matrix per image,
//! `[R | t | (h, w, f)]` with columns in LLFF's `[down, right, back]` axes, then near and far
//! bounds) and `images_N` folders (`images` for N = 1).
//!
//! Processing, as the NeRF reference code does it:
//! 1. axes: `[down, right, back]` → OpenGL `[right, up, back]`: `x = right`, `y = −down`;
//! 2. rescale: poses' translations and the bounds by `1 / (0.75 · min bound)`;
//! 3. recentre: every pose is premultiplied by the inverse of the average pose (mean centre,
//!    mean back axis, mean up), so the average camera sits at the origin looking down −z;
//! 4. intrinsics: `h, w, f` scaled to the loaded images' size;
//! 5. split: frame `i` (sorted file order) is **test** and **val** when `i % 8 == 0`
//!    (`llffhold = 8`), else train; with `holdout_outer = N > 0`, the N cameras farthest from
//!    the mean camera centre are val/test instead (an extrapolation split);
//! 6. NDC (default): rays are mapped with `near = 1` and sampled for `t ∈ [0, 1]`; without NDC,
//!    `near = 0.9 · min bound` and `far = max bound` (after rescaling).

use std::path::Path;

use super::npy::read_npy;
use crate::camera::Camera;
use crate::data_section::DataSection;
use crate::error::DataError;
use crate::scene::{Aabb, Frame, NdcSpace, SceneSplit, SourceTransform, Split};
use crate::vector::{cross, normalize};

type Mat34 = [[f64; 4]; 3];

/// The average pose of NeRF's `poses_avg`: mean centre, `z` = normalised mean back axis,
/// `x = normalise(up × z)`, `y = z × x`.
fn average_pose(poses: &[Mat34]) -> Mat34 {
    let n = poses.len() as f64;
    let sum = |c: usize| -> [f64; 3] {
        let mut s = [0.0; 3];
        for p in poses {
            for k in 0..3 {
                s[k] += p[k][c];
            }
        }
        s
    };
    let centre = sum(3).map(|v| v / n);
    let z = normalize(sum(2));
    let up = sum(1);
    let x = normalize(cross(up, z));
    let y = cross(z, x);
    [[x[0], y[0], z[0], centre[0]], [x[1], y[1], z[1], centre[1]], [x[2], y[2], z[2], centre[2]]]
}

/// [`average_pose`] of camera-to-world poses in f32 (the MPI's reference camera sits there).
pub fn mean_pose(poses: &[[[f32; 4]; 3]]) -> [[f32; 4]; 3] {
    let wide: Vec<Mat34> = poses.iter().map(|p| p.map(|r| r.map(f64::from))).collect();
    average_pose(&wide).map(|r| r.map(|v| v as f32))
}

/// `inverse(a) · b` for rigid 3×4 poses.
fn relative(a: &Mat34, b: &Mat34) -> Mat34 {
    let mut out = [[0.0; 4]; 3];
    for r in 0..3 {
        for c in 0..4 {
            // inverse(a) = [Rᵀ | −Rᵀt]
            let mut v = 0.0;
            for k in 0..3 {
                v += a[k][r] * b[k][c];
            }
            if c == 3 {
                for k in 0..3 {
                    v -= a[k][r] * a[k][3];
                }
            }
            out[r][c] = v;
        }
    }
    out
}

fn list_images(dir: &Path) -> Result<Vec<std::path::PathBuf>, DataError> {
    let entries = std::fs::read_dir(dir).map_err(|source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            DataError::NotFound { path: dir.to_path_buf() }
        } else {
            DataError::Io { path: dir.to_path_buf(), source }
        }
    })?;
    let mut files: Vec<_> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
        })
        .collect();
    files.sort();
    Ok(files)
}

/// The `count` poses whose camera centres lie farthest from their mean (ties: file order).
fn outer_cameras(poses: &[Mat34], count: usize) -> Vec<usize> {
    let n = poses.len() as f64;
    let mean = [0, 1, 2].map(|a| poses.iter().map(|p| p[a][3]).sum::<f64>() / n);
    let dist = |p: &Mat34| (0..3).map(|a| (p[a][3] - mean[a]).powi(2)).sum::<f64>();
    let mut order: Vec<usize> = (0..poses.len()).collect();
    order.sort_by(|&a, &b| dist(&poses[b]).total_cmp(&dist(&poses[a])).then(a.cmp(&b)));
    order.truncate(count.min(poses.len().saturating_sub(1)));
    order
}

/// Loads one split of an LLFF scene folder.
pub fn load_llff(root: &Path, split: Split, options: &DataSection) -> Result<SceneSplit, DataError> {
    let npy_path = root.join("poses_bounds.npy");
    let arr = read_npy(&npy_path)?;
    if arr.shape.len() != 2 || arr.shape[1] != 17 || arr.shape[0] == 0 {
        return Err(DataError::Npy { path: npy_path, message: format!("shape {:?} is not (N, 17)", arr.shape) });
    }
    if let Some(i) = arr.data.iter().position(|v| !v.is_finite()) {
        return Err(DataError::Npy { path: npy_path, message: format!("row {} holds a non-finite value", i / 17) });
    }
    let n = arr.shape[0];
    let folder = if options.llff_factor <= 1 {
        root.join("images")
    } else {
        root.join(format!("images_{}", options.llff_factor))
    };
    let files = list_images(&folder)?;
    if files.len() != n {
        return Err(DataError::BadKey {
            path: folder,
            message: format!("holds {} images but poses_bounds.npy has {n} poses", files.len()),
        });
    }
    let mut poses = Vec::with_capacity(n);
    let mut bounds = Vec::with_capacity(n);
    let mut hwf = Vec::with_capacity(n);
    for i in 0..n {
        let row = &arr.data[i * 17..(i + 1) * 17];
        let m = |r: usize, c: usize| row[r * 5 + c];
        // [down, right, back] -> [right, up, back]: new col0 = old col1, new col1 = -old col0.
        let mut p = [[0.0; 4]; 3];
        for r in 0..3 {
            p[r] = [m(r, 1), -m(r, 0), m(r, 2), m(r, 3)];
        }
        poses.push(p);
        hwf.push((m(0, 4), m(1, 4), m(2, 4)));
        bounds.push((row[15], row[16]));
    }
    // Each camera's own depth bounds: a far before its near (or a near at or behind the
    // camera) would pass the scene-wide min and max unseen.
    for (i, (near, far)) in bounds.iter().enumerate() {
        if !(*near > 0.0 && far > near) {
            return Err(DataError::BadCamera {
                path: npy_path,
                frame: files[i].strip_prefix(root).unwrap_or(&files[i]).display().to_string(),
                reason: format!("has depth bounds near {near} .. far {far} (row {i}): need 0 < near < far"),
            });
        }
    }
    let min_bound = bounds.iter().map(|b| b.0).fold(f64::INFINITY, f64::min);
    let max_bound = bounds.iter().map(|b| b.1).fold(0.0, f64::max);
    if !(min_bound > 0.0) {
        return Err(DataError::Npy { path: npy_path, message: format!("near bound {min_bound} must be positive") });
    }
    let sc = 1.0 / (min_bound * 0.75);
    for p in &mut poses {
        for row in p.iter_mut() {
            row[3] *= sc;
        }
    }
    let avg = average_pose(&poses);
    let poses: Vec<Mat34> = poses.iter().map(|p| relative(&avg, p)).collect();
    let every = options.holdout_every.max(1);
    let outer = outer_cameras(&poses, options.holdout_outer);
    let held_out = |i: usize| if options.holdout_outer > 0 { outer.contains(&i) } else { i.is_multiple_of(every) };
    let mut frames = Vec::new();
    for (i, file) in files.iter().enumerate() {
        if held_out(i) == (split == Split::Train) {
            continue;
        }
        let image = super::read_frame_image(file, options.downscale)?;
        let (h, w, f) = hwf[i];
        let s = image.width as f64 / w;
        let c2w = poses[i].map(|r| r.map(|v| v as f32));
        let camera = Camera {
            fx: (f * s) as f32,
            fy: (f * image.height as f64 / h) as f32,
            cx: image.width as f32 / 2.0,
            cy: image.height as f32 / 2.0,
            width: image.width,
            height: image.height,
            c2w,
            distortion: None,
        };
        let name = file.strip_prefix(root).unwrap_or(file).display().to_string();
        frames.push(Frame { name, camera, image });
    }
    let first = frames.first().map(|f| f.camera.clone());
    let (near, far, ndc, scene_box) = match (options.ndc, first) {
        (true, Some(c)) => (
            0.0,
            1.0,
            Some(NdcSpace {
                fx: c.fx,
                fy: c.fy,
                width: c.width,
                height: c.height,
                near: 1.0,
                depth_bounds: ((min_bound * sc) as f32, (max_bound * sc) as f32),
            }),
            Aabb::cube(1.0),
        ),
        _ => {
            let far = (max_bound * sc) as f32;
            let centres = frames.iter().map(|f| f.camera.centre());
            let cams = Aabb::around(centres).unwrap_or(Aabb::cube(0.0));
            let grow = |b: Aabb| Aabb { min: b.min.map(|v| v - far), max: b.max.map(|v| v + far) };
            ((min_bound * sc * 0.9) as f32, far, None, grow(cams))
        }
    };
    let scene = SceneSplit {
        source: npy_path,
        split,
        frames,
        near,
        far,
        scene_box,
        background: options.background_color(),
        ndc,
        warnings: Vec::new(),
        to_source: SourceTransform {
            rotation: [0, 1, 2].map(|r| [0, 1, 2].map(|c| avg[r][c] as f32)),
            translation: [0, 1, 2].map(|r| avg[r][3] as f32),
            scale: (1.0 / sc) as f32,
        },
        points: Vec::new(),
    };
    scene.check()?;
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_outer_cameras_are_the_farthest_from_the_mean_centre() {
        // Centres on the x axis at 0, 1, 2, 3, 10: mean 3.2, distances 3.2, 2.2, 1.2, 0.2, 6.8.
        let pose = |x: f64| -> Mat34 { [[1.0, 0.0, 0.0, x], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]] };
        let poses: Vec<Mat34> = [0.0, 1.0, 2.0, 3.0, 10.0].into_iter().map(pose).collect();
        assert_eq!(outer_cameras(&poses, 1), vec![4]);
        assert_eq!(outer_cameras(&poses, 2), vec![4, 0]);
        assert_eq!(outer_cameras(&poses, 0), Vec::<usize>::new());
        // At least one camera always stays for training.
        assert_eq!(outer_cameras(&poses, 9).len(), 4);
    }

    #[test]
    fn average_pose_of_identical_poses_is_that_pose_and_relative_is_identity() {
        let (s, c) = (0.6f64, 0.8f64);
        let p: Mat34 = [[c, 0.0, s, 1.0], [0.0, 1.0, 0.0, 2.0], [-s, 0.0, c, 3.0]];
        let avg = average_pose(&[p, p]);
        for r in 0..3 {
            for k in 0..4 {
                assert!((avg[r][k] - p[r][k]).abs() < 1e-12);
            }
        }
        let id = relative(&avg, &p);
        for r in 0..3 {
            for k in 0..4 {
                let want = if r == k { 1.0 } else { 0.0 };
                assert!((id[r][k] - want).abs() < 1e-12, "{id:?}");
            }
        }
    }
}
