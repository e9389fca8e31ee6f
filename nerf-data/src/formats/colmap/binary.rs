//! COLMAP's binary format (little-endian), as `read_write_model.py` reads it:
//! - `cameras.bin`: `u64` count, then per camera `i32 id, i32 model, u64 width, u64 height`
//!   and the model's `f64` parameters;
//! - `images.bin`: `u64` count, then per image `i32 id, f64 qw qx qy qz, f64 tx ty tz,
//!   i32 camera_id`, the name as NUL-terminated bytes, `u64` keypoint count and per keypoint
//!   `f64 x, f64 y, i64 point3D_id`;
//! - `points3D.bin`: `u64` count, then per point `u64 id, f64 x y z, u8 r g b, f64 error`,
//!   `u64` track length and per element `i32 image_id, i32 point2D_idx`.
//!
//! Errors name the file and the byte offset where reading failed. Counts are checked against
//! the bytes left before anything is allocated, so a corrupt count cannot exhaust memory.

use std::path::Path;

use super::model::{CameraModel, ColmapCamera, ColmapImage, ColmapModel, ColmapPoint};
use crate::error::DataError;

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8], path: &'a Path) -> Self {
        Self { bytes, pos: 0, path }
    }

    fn fail(&self, at: usize, message: String) -> DataError {
        DataError::Colmap { path: self.path.to_path_buf(), at: format!("byte {at}"), message }
    }

    fn take<const N: usize>(&mut self, what: &str) -> Result<[u8; N], DataError> {
        let end = self.pos + N;
        let Some(chunk) = self.bytes.get(self.pos..end) else {
            return Err(
                self.fail(self.pos, format!("truncated: {what} needs {N} bytes, {} left", self.bytes.len() - self.pos))
            );
        };
        self.pos = end;
        Ok(chunk.try_into().unwrap_or([0; N]))
    }

    fn u64(&mut self, what: &str) -> Result<u64, DataError> {
        self.take::<8>(what).map(u64::from_le_bytes)
    }

    fn i64(&mut self, what: &str) -> Result<i64, DataError> {
        self.take::<8>(what).map(i64::from_le_bytes)
    }

    fn i32(&mut self, what: &str) -> Result<i32, DataError> {
        self.take::<4>(what).map(i32::from_le_bytes)
    }

    fn u8(&mut self, what: &str) -> Result<u8, DataError> {
        self.take::<1>(what).map(|b| b[0])
    }

    fn f64(&mut self, what: &str) -> Result<f64, DataError> {
        let at = self.pos;
        let v = self.take::<8>(what).map(f64::from_le_bytes)?;
        if v.is_finite() { Ok(v) } else { Err(self.fail(at, format!("{what} is not finite"))) }
    }

    /// A non-negative `i32` id.
    fn id(&mut self, what: &str) -> Result<u32, DataError> {
        let at = self.pos;
        let v = self.i32(what)?;
        u32::try_from(v).map_err(|_| self.fail(at, format!("{what} {v} is negative")))
    }

    /// A count of items of at least `min_bytes` each, refused when the file cannot hold them.
    fn count(&mut self, what: &str, min_bytes: usize) -> Result<usize, DataError> {
        let at = self.pos;
        let n = self.u64(what)?;
        let left = (self.bytes.len() - self.pos) as u64;
        if n.saturating_mul(min_bytes as u64) > left {
            return Err(self.fail(at, format!("truncated: {what} is {n}, but only {left} bytes follow")));
        }
        Ok(n as usize)
    }

    fn name(&mut self) -> Result<String, DataError> {
        let at = self.pos;
        let rest = &self.bytes[self.pos..];
        let Some(end) = rest.iter().position(|&b| b == 0) else {
            return Err(self.fail(at, "truncated: an image name has no terminating NUL byte".into()));
        };
        let name = std::str::from_utf8(&rest[..end]).map_err(|_| self.fail(at, "an image name is not UTF-8".into()))?;
        self.pos += end + 1;
        Ok(name.to_owned())
    }

    fn done(&self) -> Result<(), DataError> {
        if self.pos == self.bytes.len() {
            Ok(())
        } else {
            Err(self.fail(self.pos, format!("{} bytes after the last entry", self.bytes.len() - self.pos)))
        }
    }
}

/// Parses `cameras.bin`.
pub fn parse_cameras(bytes: &[u8], path: &Path) -> Result<Vec<ColmapCamera>, DataError> {
    let mut r = Reader::new(bytes, path);
    let n = r.count("the camera count", 24)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let id = r.id("a camera id")?;
        let at = r.pos;
        let model_id = r.i32("a camera model id")?;
        let model = CameraModel::from_id(model_id)
            .ok_or_else(|| r.fail(at, format!("camera {id}: unknown camera model id {model_id}")))?;
        let width = r.u64("a camera width")?;
        let height = r.u64("a camera height")?;
        let params = (0..model.num_params).map(|_| r.f64("a camera parameter")).collect::<Result<_, _>>()?;
        out.push(ColmapCamera { id, model, width, height, params });
    }
    r.done()?;
    Ok(out)
}

/// Parses `images.bin`.
pub fn parse_images(bytes: &[u8], path: &Path) -> Result<Vec<ColmapImage>, DataError> {
    let mut r = Reader::new(bytes, path);
    let n = r.count("the image count", 73)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let at = r.pos;
        let id = r.id("an image id")?;
        let mut qvec = [0.0; 4];
        for v in &mut qvec {
            *v = r.f64("a quaternion entry")?;
        }
        if qvec.iter().map(|v| v * v).sum::<f64>() < 1e-12 {
            return Err(r.fail(at, format!("image {id}: the quaternion is zero")));
        }
        let mut tvec = [0.0; 3];
        for v in &mut tvec {
            *v = r.f64("a translation entry")?;
        }
        let camera_id = r.id("a camera id")?;
        let name = r.name()?;
        let k = r.count("a keypoint count", 24)?;
        let mut points2d = Vec::with_capacity(k);
        for _ in 0..k {
            let x = r.f64("a keypoint x")?;
            let y = r.f64("a keypoint y")?;
            points2d.push(([x, y], r.i64("a keypoint's point id")?));
        }
        out.push(ColmapImage { id, qvec, tvec, camera_id, name, points2d });
    }
    r.done()?;
    Ok(out)
}

/// Parses `points3D.bin`.
pub fn parse_points(bytes: &[u8], path: &Path) -> Result<Vec<ColmapPoint>, DataError> {
    let mut r = Reader::new(bytes, path);
    let n = r.count("the point count", 51)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let id = r.u64("a point id")?;
        let mut xyz = [0.0; 3];
        for v in &mut xyz {
            *v = r.f64("a coordinate")?;
        }
        let rgb = [r.u8("a colour")?, r.u8("a colour")?, r.u8("a colour")?];
        let error = r.take::<8>("a reprojection error").map(f64::from_le_bytes)?;
        let len = r.count("a track length", 8)?;
        let mut track = Vec::with_capacity(len);
        for _ in 0..len {
            track.push((r.id("a track image id")?, r.id("a track keypoint index")?));
        }
        out.push(ColmapPoint { id, xyz, rgb, error, track });
    }
    r.done()?;
    Ok(out)
}

/// Writes `model` in the binary format to `dir` (`cameras.bin`, `images.bin`, `points3D.bin`).
pub fn write_binary(model: &ColmapModel, dir: &Path) -> Result<(), DataError> {
    let mut cameras = (model.cameras.len() as u64).to_le_bytes().to_vec();
    for c in model.cameras.values() {
        cameras.extend((c.id as i32).to_le_bytes());
        cameras.extend(c.model.id.to_le_bytes());
        cameras.extend(c.width.to_le_bytes());
        cameras.extend(c.height.to_le_bytes());
        c.params.iter().for_each(|p| cameras.extend(p.to_le_bytes()));
    }
    let mut images = (model.images.len() as u64).to_le_bytes().to_vec();
    for im in &model.images {
        images.extend((im.id as i32).to_le_bytes());
        im.qvec.iter().chain(&im.tvec).for_each(|v| images.extend(v.to_le_bytes()));
        images.extend((im.camera_id as i32).to_le_bytes());
        images.extend(im.name.as_bytes());
        images.push(0);
        images.extend((im.points2d.len() as u64).to_le_bytes());
        for ([x, y], p) in &im.points2d {
            images.extend(x.to_le_bytes());
            images.extend(y.to_le_bytes());
            images.extend(p.to_le_bytes());
        }
    }
    let mut points = (model.points.len() as u64).to_le_bytes().to_vec();
    for p in &model.points {
        points.extend(p.id.to_le_bytes());
        p.xyz.iter().for_each(|v| points.extend(v.to_le_bytes()));
        points.extend(p.rgb);
        points.extend(p.error.to_le_bytes());
        points.extend((p.track.len() as u64).to_le_bytes());
        for (i, k) in &p.track {
            points.extend((*i as i32).to_le_bytes());
            points.extend((*k as i32).to_le_bytes());
        }
    }
    for (name, bytes) in [("cameras.bin", cameras), ("images.bin", images), ("points3D.bin", points)] {
        crate::atomic_file::atomic_write(&dir.join(name), &bytes)?;
    }
    Ok(())
}
