//! COLMAP's text format: `cameras.txt`, `images.txt` (two lines per image: the pose, then the
//! keypoints, which may be an empty line) and `points3D.txt`; `#` starts a comment line.
//! Errors name the file and the line (1-based).

use std::path::Path;

use super::model::{CameraModel, ColmapCamera, ColmapImage, ColmapModel, ColmapPoint};
use crate::error::DataError;

fn err(path: &Path, line: usize, message: String) -> DataError {
    DataError::Colmap { path: path.to_path_buf(), at: format!("line {line}"), message }
}

/// Parses field `i` of `fields` as `T`, naming it on failure.
fn field<T: std::str::FromStr>(
    fields: &[&str],
    i: usize,
    what: &str,
    path: &Path,
    line: usize,
) -> Result<T, DataError> {
    let raw = fields.get(i).ok_or_else(|| err(path, line, format!("missing {what} (field {})", i + 1)))?;
    raw.parse().map_err(|_| err(path, line, format!("{what} `{raw}` is not a valid number")))
}

fn finite(v: f64, what: &str, path: &Path, line: usize) -> Result<f64, DataError> {
    if v.is_finite() { Ok(v) } else { Err(err(path, line, format!("{what} is not finite"))) }
}

/// The non-comment lines with their 1-based numbers.
fn content(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

/// `CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]`
pub fn parse_cameras(text: &str, path: &Path) -> Result<Vec<ColmapCamera>, DataError> {
    let mut out = Vec::new();
    for (n, line) in content(text) {
        let f: Vec<&str> = line.split_whitespace().collect();
        let id = field(&f, 0, "CAMERA_ID", path, n)?;
        let name = f.get(1).ok_or_else(|| err(path, n, "missing MODEL (field 2)".into()))?;
        let model = CameraModel::from_name(name)
            .ok_or_else(|| err(path, n, format!("camera {id}: unknown camera model `{name}`")))?;
        let width = field(&f, 2, "WIDTH", path, n)?;
        let height = field(&f, 3, "HEIGHT", path, n)?;
        if f.len() != 4 + model.num_params {
            return Err(err(
                path,
                n,
                format!(
                    "camera {id}: {} takes {} parameters, the line has {}",
                    model.name,
                    model.num_params,
                    f.len() - 4
                ),
            ));
        }
        let params = (0..model.num_params)
            .map(|k| {
                field::<f64>(&f, 4 + k, "a camera parameter", path, n)
                    .and_then(|v| finite(v, "a camera parameter", path, n))
            })
            .collect::<Result<_, _>>()?;
        out.push(ColmapCamera { id, model, width, height, params });
    }
    Ok(out)
}

/// `IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME`, then `POINTS2D[] as (X, Y, POINT3D_ID)`.
pub fn parse_images(text: &str, path: &Path) -> Result<Vec<ColmapImage>, DataError> {
    let mut out = Vec::new();
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    while let Some((n, line)) = lines.next() {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 10 {
            return Err(err(
                path,
                n,
                format!(
                    "an image line needs IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME (10 fields), it has {}",
                    f.len()
                ),
            ));
        }
        let id = field(&f, 0, "IMAGE_ID", path, n)?;
        let mut q = [0.0; 4];
        for (k, v) in q.iter_mut().enumerate() {
            *v = finite(field(&f, 1 + k, "a quaternion entry", path, n)?, "a quaternion entry", path, n)?;
        }
        let mut t = [0.0; 3];
        for (k, v) in t.iter_mut().enumerate() {
            *v = finite(field(&f, 5 + k, "a translation entry", path, n)?, "a translation entry", path, n)?;
        }
        if q.iter().map(|v| v * v).sum::<f64>() < 1e-12 {
            return Err(err(path, n, format!("image {id}: the quaternion is zero")));
        }
        let camera_id = field(&f, 8, "CAMERA_ID", path, n)?;
        // Names may hold spaces: everything after CAMERA_ID.
        let name = f[9..].join(" ");
        let mut points2d = Vec::new();
        if let Some((m, keypoints)) = lines.next() {
            let k: Vec<&str> = keypoints.split_whitespace().collect();
            if !k.len().is_multiple_of(3) {
                return Err(err(
                    path,
                    m,
                    format!("image {id}: keypoints come in triples (X Y POINT3D_ID), {} fields", k.len()),
                ));
            }
            for c in k.chunks(3) {
                let x = finite(field(c, 0, "a keypoint X", path, m)?, "a keypoint X", path, m)?;
                let y = finite(field(c, 1, "a keypoint Y", path, m)?, "a keypoint Y", path, m)?;
                points2d.push(([x, y], field(c, 2, "a POINT3D_ID", path, m)?));
            }
        }
        out.push(ColmapImage { id, qvec: q, tvec: t, camera_id, name, points2d });
    }
    Ok(out)
}

/// `POINT3D_ID X Y Z R G B ERROR TRACK[] as (IMAGE_ID, POINT2D_IDX)`
pub fn parse_points(text: &str, path: &Path) -> Result<Vec<ColmapPoint>, DataError> {
    let mut out = Vec::new();
    for (n, line) in content(text) {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 8 || !(f.len() - 8).is_multiple_of(2) {
            return Err(err(
                path,
                n,
                format!(
                    "a point line is POINT3D_ID X Y Z R G B ERROR then (IMAGE_ID POINT2D_IDX) pairs; {} fields",
                    f.len()
                ),
            ));
        }
        let id = field(&f, 0, "POINT3D_ID", path, n)?;
        let mut xyz = [0.0; 3];
        for (k, v) in xyz.iter_mut().enumerate() {
            *v = finite(field(&f, 1 + k, "a coordinate", path, n)?, "a coordinate", path, n)?;
        }
        let mut rgb = [0u8; 3];
        for (k, v) in rgb.iter_mut().enumerate() {
            *v = field(&f, 4 + k, "a colour (0..255)", path, n)?;
        }
        let error = field(&f, 7, "ERROR", path, n)?;
        let track = f[8..]
            .chunks(2)
            .map(|c| Ok((field(c, 0, "a track IMAGE_ID", path, n)?, field(c, 1, "a track POINT2D_IDX", path, n)?)))
            .collect::<Result<_, DataError>>()?;
        out.push(ColmapPoint { id, xyz, rgb, error, track });
    }
    Ok(out)
}

/// Writes `model` in the text format to `dir` (`cameras.txt`, `images.txt`, `points3D.txt`),
/// with full `f64` precision (Rust's shortest round-trip formatting).
pub fn write_text(model: &ColmapModel, dir: &Path) -> Result<(), DataError> {
    use std::fmt::Write;
    let mut cameras = String::from(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n",
    );
    for c in model.cameras.values() {
        let _ = write!(cameras, "{} {} {} {}", c.id, c.model.name, c.width, c.height);
        for p in &c.params {
            let _ = write!(cameras, " {p:?}");
        }
        cameras.push('\n');
    }
    let mut images = String::from(
        "# Image list with two lines of data per image:\n\
         #   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n\
         #   POINTS2D[] as (X, Y, POINT3D_ID)\n",
    );
    for im in &model.images {
        let [qw, qx, qy, qz] = im.qvec;
        let [tx, ty, tz] = im.tvec;
        let _ =
            writeln!(images, "{} {qw:?} {qx:?} {qy:?} {qz:?} {tx:?} {ty:?} {tz:?} {} {}", im.id, im.camera_id, im.name);
        let kp: Vec<String> = im.points2d.iter().map(|([x, y], p)| format!("{x:?} {y:?} {p}")).collect();
        images.push_str(&kp.join(" "));
        images.push('\n');
    }
    let mut points = String::from(
        "# 3D point list with one line of data per point:\n#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[]\n",
    );
    for p in &model.points {
        let [x, y, z] = p.xyz;
        let [r, g, b] = p.rgb;
        let _ = write!(points, "{} {x:?} {y:?} {z:?} {r} {g} {b} {:?}", p.id, p.error);
        for (i, k) in &p.track {
            let _ = write!(points, " {i} {k}");
        }
        points.push('\n');
    }
    for (name, text) in [("cameras.txt", cameras), ("images.txt", images), ("points3D.txt", points)] {
        crate::atomic_file::atomic_write(&dir.join(name), text.as_bytes())?;
    }
    Ok(())
}
