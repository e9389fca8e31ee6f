use std::path::{Path, PathBuf};

use burn::prelude::*;
use nerf_core::config::Backend;

/// The workspace root (the folder holding `configs/`).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Checks that wgpu runs here. Tests that need it are `#[ignore]`d when the crate was built on
/// a machine without a Vulkan driver (`tests/skips.rs`), so reaching this without a usable
/// adapter is a failure, not a skip.
pub fn require_wgpu(test: &str) {
    if let Err(why) = nerf_cli::backend::available(Backend::Wgpu) {
        panic!("{test}: wgpu is unavailable although a Vulkan driver is installed: {why}");
    }
}

/// A float tensor's values as `f32`, whatever the backend's storage.
pub fn tensor_values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().iter::<f32>().collect()
}

/// The largest `|aᵢ − bᵢ|` of two equally long slices (panics when their lengths differ).
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// `../shared/data/<sub>` beside the checkout. Tests that read it are `#[ignore]`d when the
/// crate was built without that folder (`tests/skips.rs`), so a missing path here fails.
pub fn shared_data(test: &str, sub: &str) -> PathBuf {
    let path = repo_root().join("../shared/data").join(sub);
    assert!(path.exists(), "{test}: {} is missing", path.display());
    path
}

/// Every file under `dir` with one of `extensions`, in no set order, skipping build output and
/// VCS folders (`target`, `.git`, `runs`, `out`, `bench-results`, `gpu-carry`).
pub fn files_under(dir: &Path, extensions: &[&str]) -> Vec<PathBuf> {
    fn walk(dir: &Path, extensions: &[&str], out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).expect("readable folder").flatten() {
            let path = entry.path();
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            if path.is_dir() {
                if !matches!(name.as_str(), "target" | ".git" | "runs" | "out" | "bench-results" | "gpu-carry") {
                    walk(&path, extensions, out);
                }
            } else if path.extension().is_some_and(|e| extensions.iter().any(|x| e == *x)) {
                out.push(path);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, extensions, &mut out);
    out
}
