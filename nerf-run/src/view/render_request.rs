//! The camera a page asks the viewer to render: a JSON body
//! `{"eye": [x, y, z], "target": [x, y, z], "up": [x, y, z], "fov_y": degrees, "width": W,
//! "height": H, "view": "rgb" | "depth" | "opacity"}` (`up` defaults to +y, `view` to `rgb`),
//! in the scene's world coordinates. A pinhole camera at `eye` looking at `target`, square
//! pixels, the principal point at the image centre, `fy = (H / 2) / tan(fov_y / 2)` (three.js's
//! and nerfstudio's convention for a vertical field of view).

use nerf_data::{Camera, look_at};
use serde::Deserialize;

/// The largest side a render may have, in pixels.
pub const MAX_SIDE: usize = 2048;
/// The most pixels a render may have (1024²): past it a request is refused, not queued.
pub const MAX_PIXELS: usize = 1024 * 1024;

/// Which map of the render the page shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ViewKind {
    #[default]
    Rgb,
    /// Expected depth, near white … far black.
    Depth,
    /// Accumulated opacity, black (empty) … white (opaque).
    Opacity,
}

/// A render request, as the page sends it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderRequest {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    #[serde(default = "default_up")]
    pub up: [f32; 3],
    /// Vertical field of view in degrees, in (0, 180).
    pub fov_y: f32,
    pub width: usize,
    pub height: usize,
    #[serde(default)]
    pub view: ViewKind,
}

fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

/// The pinhole camera of a `width` × `height` image with the vertical field of view `fov_y`
/// (degrees) and the pose `c2w`.
pub fn perspective_camera(c2w: [[f32; 4]; 3], fov_y: f32, width: usize, height: usize) -> Camera {
    let fy = height as f32 / 2.0 / (fov_y.to_radians() / 2.0).tan();
    Camera { fx: fy, fy, cx: width as f32 / 2.0, cy: height as f32 / 2.0, width, height, c2w, distortion: None }
}

/// Refuses an image size past the limits ([`MAX_SIDE`], [`MAX_PIXELS`]) or of no pixels.
pub fn check_size(width: usize, height: usize) -> Result<(), String> {
    if width == 0 || height == 0 {
        return Err(format!("a {width}x{height} image has no pixels"));
    }
    if width > MAX_SIDE || height > MAX_SIDE || width.saturating_mul(height) > MAX_PIXELS {
        return Err(format!(
            "{width}x{height} is past the viewer's limit ({MAX_SIDE} pixels a side, {MAX_PIXELS} pixels in all)"
        ));
    }
    Ok(())
}

impl RenderRequest {
    /// Parses and checks a request body; the error says what is wrong, for a 400 answer.
    pub fn parse(body: &[u8]) -> Result<Self, String> {
        let r: Self = serde_json::from_slice(body).map_err(|e| format!("malformed camera JSON: {e}"))?;
        r.check()?;
        Ok(r)
    }

    fn check(&self) -> Result<(), String> {
        let all = self.eye.iter().chain(&self.target).chain(&self.up).chain([&self.fov_y]);
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err("camera values must be finite numbers".into());
        }
        if !(self.fov_y > 0.5 && self.fov_y < 179.5) {
            return Err(format!("fov_y = {} degrees: it must be in (0.5, 179.5)", self.fov_y));
        }
        let d = [0, 1, 2].map(|k| self.target[k] - self.eye[k]);
        if d.iter().map(|v| v * v).sum::<f32>() < 1e-12 {
            return Err("eye and target are the same point: there is no viewing direction".into());
        }
        if self.up.iter().map(|v| v * v).sum::<f32>() < 1e-12 {
            return Err("up is the zero vector".into());
        }
        check_size(self.width, self.height)
    }

    /// The camera to render.
    pub fn camera(&self) -> Camera {
        perspective_camera(look_at(self.eye, self.target, self.up), self.fov_y, self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(extra: &str) -> String {
        format!(r#"{{"eye": [0, 0, 4], "target": [0, 0, 0], "fov_y": 90, "width": 64, "height": 32{extra}}}"#)
    }

    #[test]
    fn a_90_degree_view_has_a_focal_length_of_half_the_height() {
        let r = RenderRequest::parse(body("").as_bytes()).expect("valid");
        let c = r.camera();
        assert!((c.fy - 16.0).abs() < 1e-4 && (c.fx - 16.0).abs() < 1e-4, "{c:?}");
        assert_eq!((c.cx, c.cy, c.width, c.height), (32.0, 16.0, 64, 32));
        // Looking down −z from (0, 0, 4): the pose is the identity rotation at the eye.
        assert_eq!(c.c2w, [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 4.0]]);
        assert_eq!(r.view, ViewKind::Rgb);
        assert_eq!(RenderRequest::parse(body(r#", "view": "depth""#).as_bytes()).expect("depth").view, ViewKind::Depth);
    }

    #[test]
    fn bad_requests_are_refused_with_a_reason() {
        let cases = [
            ("{", "malformed camera JSON"),
            (r#"{"eye": [0, 0]}"#, "malformed camera JSON"),
            (&body(r#", "zoom": 2"#), "unknown field `zoom`"),
            (&body(r#", "view": "normals""#), "unknown variant `normals`"),
            (&body("").replace("\"fov_y\": 90", "\"fov_y\": 180"), "fov_y = 180"),
            (&body("").replace("[0, 0, 4]", "[0, 0, 0]"), "same point"),
            (&body("").replace("\"width\": 64", "\"width\": 100000"), "past the viewer's limit"),
            (&body("").replace("\"width\": 64, \"height\": 32", "\"width\": 1100, \"height\": 1100"), "past"),
            (&body("").replace("\"width\": 64", "\"width\": 0"), "no pixels"),
            (&body("").replace("\"width\": 64", "\"width\": -3"), "malformed camera JSON"),
            (&body(r#", "up": [0, 0, 0]"#), "zero vector"),
        ];
        for (text, needle) in cases {
            let e = RenderRequest::parse(text.as_bytes()).expect_err(text);
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
}
