//! Helpers shared by the `nerf-cli` integration tests: running the binary, scratch folders,
//! reading a run's outputs, and the one-line error check.

#![allow(dead_code)] // each test file uses its own subset

pub mod browser;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nerf_cli::run::summary::Summary;
use nerf_data::{FOV_X, ProceduralScene, Split};

/// Runs `nerf-cli ARGS` from the crate folder (the presets' relative paths resolve from there).
pub fn cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nerf-cli"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("nerf-cli runs")
}

/// A path as a command-line argument (test paths are UTF-8).
pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The repository's `configs/` folder.
pub fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

/// A fresh, empty folder for one test (`tag` names the test file, `name` the test).
pub fn scratch(tag: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nerf-{tag}-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Asserts the command succeeded (printing its output otherwise); returns its stdout.
pub fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Asserts the command failed with exactly one `error: ` line on stderr mentioning `needle`,
/// and no panic.
pub fn assert_one_line_error(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, got success; stderr: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one error line, got:\n{stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    assert!(lines[0].contains(needle), "error should mention {needle:?}: {stderr}");
    assert!(!stderr.contains("panicked") && !stderr.contains("backtrace"), "{stderr}");
}

/// A run directory's `summary.json`, typed.
pub fn read_summary(run: &Path) -> Summary {
    serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).expect("summary")).expect("typed")
}

/// Writes the procedural scene as a Blender-format folder (RGBA PNGs, transforms JSON), with
/// `white = true` replacing every image by opaque white.
pub fn blender_copy(dir: &Path, white: bool) {
    let scene = ProceduralScene::default();
    for (split, count) in [(Split::Train, 12), (Split::Val, 2)] {
        let s = scene.split(split, count, 24, [1.0; 3]);
        std::fs::create_dir_all(dir.join(split.to_string())).expect("mkdir");
        let mut frames = Vec::new();
        for (i, f) in s.frames.iter().enumerate() {
            let data = if white { vec![255u8; 24 * 24 * 4] } else { f.image.data.clone() };
            image::RgbaImage::from_raw(24, 24, data)
                .expect("rgba")
                .save(dir.join(format!("{split}/r_{i}.png")))
                .expect("png");
            let mut m: Vec<Vec<f32>> = f.camera.c2w.iter().map(|r| r.to_vec()).collect();
            m.push(vec![0.0, 0.0, 0.0, 1.0]);
            frames.push(serde_json::json!({"file_path": format!("./{split}/r_{i}"), "transform_matrix": m}));
        }
        let json = serde_json::json!({"camera_angle_x": FOV_X, "frames": frames});
        std::fs::write(dir.join(format!("transforms_{split}.json")), json.to_string()).expect("json");
    }
}
