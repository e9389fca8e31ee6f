//! nerfstudio's camera-path JSON (what its viewer's "render" panel saves and `ns-render
//! camera-path` reads), written by this viewer's page and read by
//! `nerf-cli render --path FILE.json`:
//!
//! ```json
//! { "camera_type": "perspective", "render_width": 640, "render_height": 480, "fps": 24,
//!   "seconds": 4, "keyframes": [...],
//!   "camera_path": [ { "camera_to_world": [16 numbers], "fov": 50, "aspect": 1.333 }, ... ] }
//! ```
//!
//! `camera_to_world` is the 4 × 4 camera-to-world matrix, row-major, in OpenGL's camera axes
//! (x right, y up, looking down −z: this project's convention too), in the scene's world
//! coordinates; `fov` is the vertical field of view in degrees, and, as in nerfstudio, every
//! frame is `render_width` × `render_height` with `fy = fx = (render_height / 2) / tan(fov / 2)`
//! (`aspect` is the page's preview shape and is not used). Other fields nerfstudio writes
//! (`smoothness_value`, `is_cycle`, `crop`, …) are kept by the viewer and ignored here. Only
//! perspective paths are rendered; fisheye and equirectangular ones are refused by name.

use std::path::Path;

use nerf_data::Camera;
use serde::{Deserialize, Serialize};

use super::render_request::{check_size, perspective_camera};

/// The most cameras a path may hold (as `render --frames`: an hour of video at 25 frames a
/// second, ten times over).
pub const MAX_PATH_CAMERAS: usize = 1_000_000;
/// The largest camera-path file read (a camera is about 150 bytes of JSON): checked before the
/// file is read, so a runaway path costs no memory.
pub const MAX_PATH_BYTES: u64 = 256 * 1024 * 1024;

/// One camera of a path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathCamera {
    pub camera_to_world: Vec<f32>,
    pub fov: f32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aspect: Option<f32>,
}

fn perspective() -> String {
    "perspective".into()
}

fn default_fps() -> f32 {
    24.0
}

/// A camera path file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraPath {
    #[serde(default = "perspective")]
    pub camera_type: String,
    pub render_width: usize,
    pub render_height: usize,
    #[serde(default = "default_fps")]
    pub fps: f32,
    pub camera_path: Vec<PathCamera>,
}

impl CameraPath {
    /// Parses and checks a path; `origin` names it in errors (a file, or "the page's path").
    pub fn parse(text: &[u8], origin: &str) -> Result<Self, String> {
        let path: Self = serde_json::from_slice(text).map_err(|e| format!("{origin}: not a camera path: {e}"))?;
        path.check().map_err(|e| format!("{origin}: {e}"))?;
        Ok(path)
    }

    /// Reads and checks the camera path in `file`.
    pub fn load(file: &Path) -> Result<Self, String> {
        let size = std::fs::metadata(file).map_err(|e| format!("cannot read {}: {e}", file.display()))?.len();
        if size > MAX_PATH_BYTES {
            return Err(format!(
                "{}: {size} bytes is more than a camera path of {MAX_PATH_CAMERAS} cameras \
                 ({MAX_PATH_BYTES} bytes at most)",
                file.display()
            ));
        }
        let text = std::fs::read(file).map_err(|e| format!("cannot read {}: {e}", file.display()))?;
        Self::parse(&text, &file.display().to_string())
    }

    fn check(&self) -> Result<(), String> {
        if self.camera_type != "perspective" {
            return Err(format!(
                "camera_type {:?} is not rendered here: only \"perspective\" paths are",
                self.camera_type
            ));
        }
        check_size(self.render_width, self.render_height).map_err(|e| format!("render size: {e}"))?;
        if self.camera_path.is_empty() {
            return Err("camera_path has no cameras".into());
        }
        if self.camera_path.len() > MAX_PATH_CAMERAS {
            return Err(format!("camera_path has {} cameras; at most {MAX_PATH_CAMERAS}", self.camera_path.len()));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(format!("fps = {} must be above 0", self.fps));
        }
        for (i, cam) in self.camera_path.iter().enumerate() {
            self.camera(i, cam).map_err(|e| format!("camera_path[{i}]: {e}"))?;
        }
        Ok(())
    }

    fn camera(&self, _index: usize, cam: &PathCamera) -> Result<Camera, String> {
        let m = &cam.camera_to_world;
        if m.len() != 16 {
            return Err(format!("camera_to_world has {} values, not 16 (a row-major 4x4 matrix)", m.len()));
        }
        if !(cam.fov.is_finite() && cam.fov > 0.5 && cam.fov < 179.5) {
            return Err(format!("fov = {} degrees must be in (0.5, 179.5)", cam.fov));
        }
        let last = [m[12], m[13], m[14], m[15]];
        if last.iter().zip([0.0, 0.0, 0.0, 1.0]).any(|(a, b)| (a - b).abs() > 1e-4) {
            return Err(format!("camera_to_world's last row is {last:?}, not [0, 0, 0, 1]"));
        }
        let c2w = [0, 1, 2].map(|r| [m[4 * r], m[4 * r + 1], m[4 * r + 2], m[4 * r + 3]]);
        let camera = perspective_camera(c2w, cam.fov, self.render_width, self.render_height);
        match camera.problem() {
            Some(p) => Err(format!("camera_to_world {p}")),
            None => Ok(camera),
        }
    }

    /// The cameras to render, in order.
    pub fn cameras(&self) -> Vec<Camera> {
        self.camera_path.iter().enumerate().filter_map(|(i, c)| self.camera(i, c).ok()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_past_its_bounds_is_refused_before_it_is_rendered() {
        let cam = r#"{"camera_to_world": [1,0,0,0, 0,1,0,0, 0,0,1,4, 0,0,0,1], "fov": 50}"#;
        let many = vec![cam; MAX_PATH_CAMERAS + 1].join(",");
        let text = format!(r#"{{"render_width": 4, "render_height": 4, "camera_path": [{many}]}}"#);
        let e = CameraPath::parse(text.as_bytes(), "big.json").expect_err("too many cameras");
        assert!(e.contains("1000001 cameras; at most 1000000"), "{e}");
        let dir = std::env::temp_dir().join(format!("nerf-path-bound-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let file = dir.join("huge.json");
        std::fs::File::create(&file).and_then(|f| f.set_len(MAX_PATH_BYTES + 1)).expect("a sparse file");
        let e = CameraPath::load(&file).expect_err("too large");
        assert!(e.contains("huge.json") && e.contains("bytes at most"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    const PATH: &str = r#"{"camera_type": "perspective", "render_width": 40, "render_height": 20, "fps": 12,
        "seconds": 1, "smoothness_value": 0.5, "is_cycle": false, "keyframes": [],
        "camera_path": [
          {"camera_to_world": [1,0,0,0, 0,1,0,0, 0,0,1,4, 0,0,0,1], "fov": 90, "aspect": 2},
          {"camera_to_world": [0,0,1,4, 0,1,0,0, -1,0,0,0, 0,0,0,1], "fov": 60}]}"#;

    #[test]
    fn a_nerfstudio_path_gives_its_cameras_row_major_with_the_vertical_fov() {
        let path = CameraPath::parse(PATH.as_bytes(), "test").expect("valid");
        let cams = path.cameras();
        assert_eq!(cams.len(), 2);
        assert_eq!((cams[0].width, cams[0].height), (40, 20));
        // fov 90: fy = (20 / 2) / tan(45°) = 10; fov 60: 10 / tan(30°) = 17.32.
        assert!((cams[0].fy - 10.0).abs() < 1e-4 && (cams[0].fx - 10.0).abs() < 1e-4);
        assert!((cams[1].fy - 10.0 / (30f32.to_radians()).tan()).abs() < 1e-3);
        assert_eq!(cams[0].c2w[2][3], 4.0);
        assert_eq!(cams[1].c2w[0], [0.0, 0.0, 1.0, 4.0], "row-major: the first row is the first 4 values");
        assert_eq!(path.fps, 12.0);
    }

    #[test]
    fn bad_paths_name_the_camera_and_the_problem() {
        let cases = [
            (PATH.replace("\"perspective\"", "\"fisheye\""), "camera_type \"fisheye\""),
            (
                PATH.replace("0,0,1,4, 0,0,0,1], \"fov\": 90", "0,0,1,4], \"fov\": 90"),
                "camera_path[0]: camera_to_world has 12",
            ),
            (PATH.replace("\"fov\": 60", "\"fov\": 0"), "camera_path[1]: fov = 0"),
            (PATH.replace("-1,0,0,0, 0,0,0,1", "-2,0,0,0, 0,0,0,1"), "camera_path[1]: camera_to_world rotation"),
            (PATH.replace("0,0,1,4, 0,0,0,1], \"fov\": 90", "0,0,1,4, 0,0,1,1], \"fov\": 90"), "last row"),
            (PATH.replace("\"render_width\": 40", "\"render_width\": 9000"), "render size"),
            (PATH.replace("\"fps\": 12", "\"fps\": 0"), "fps = 0"),
            ("{\"render_width\": 4, \"render_height\": 4, \"camera_path\": []}".into(), "no cameras"),
            ("[]".into(), "test: not a camera path"),
        ];
        for (text, needle) in cases {
            let e = CameraPath::parse(text.as_bytes(), "test").expect_err(needle);
            assert!(e.starts_with("test: ") && e.contains(needle), "{needle}: {e}");
        }
    }
}
