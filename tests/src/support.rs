use std::path::PathBuf;

use burn::prelude::*;
use nerf_core::config::Backend;

/// The workspace root (the folder holding `configs/`).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Whether the wgpu tests can run. Without an adapter they skip with a loud message, unless
/// `NERF_REQUIRE_WGPU=1` (set by `.ci/run`), where a missing adapter fails the test.
pub fn require_wgpu(test: &str) -> bool {
    match nerf_cli::backend::available(Backend::Wgpu) {
        Ok(()) => true,
        Err(why) => {
            if std::env::var("NERF_REQUIRE_WGPU").as_deref() == Ok("1") {
                panic!("{test}: NERF_REQUIRE_WGPU=1 but wgpu is unavailable: {why}");
            }
            eprintln!("\n!!!!!!!! SKIPPED {test}: wgpu is unavailable here: {why} !!!!!!!!\n");
            false
        }
    }
}

/// A float tensor's values as `f32`, whatever the backend's storage.
pub fn tensor_values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().iter::<f32>().collect()
}

/// `../shared/data` beside the checkout, or `None` (with a loud message) when it is absent.
/// With `NERF_REQUIRE_DATA=1` (set by `.ci/run`) a missing folder fails the test instead.
pub fn shared_data(test: &str, sub: &str) -> Option<PathBuf> {
    let path = repo_root().join("../shared/data").join(sub);
    if path.exists() {
        return Some(path);
    }
    if std::env::var("NERF_REQUIRE_DATA").as_deref() == Ok("1") {
        panic!("{test}: NERF_REQUIRE_DATA=1 but {} is missing", path.display());
    }
    eprintln!("\n!!!!!!!! SKIPPED {test}: {} is absent !!!!!!!!\n", path.display());
    None
}
