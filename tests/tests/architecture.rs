//! The rooms of docs/architecture.md, pinned: only nerf-cli names a backend (outside tests),
//! nerf-data has no Burn, nerf-cli stays a thin layer, and the trainer, the evaluator and the
//! exporter see a method only through `SceneModel`.

use std::path::{Path, PathBuf};

use nerf_tests::{files_under, repo_root};

/// The non-test code of `file`: the lines before its first `#[cfg(test)]`.
fn code_of(file: &Path) -> String {
    let text = std::fs::read_to_string(file).expect("read");
    text.split("#[cfg(test)]").next().unwrap_or("").to_owned()
}

fn crate_code(krate: &str) -> Vec<(PathBuf, String)> {
    files_under(&repo_root().join(krate).join("src"), &["rs"]).into_iter().map(|f| (f.clone(), code_of(&f))).collect()
}

#[test]
fn only_nerf_cli_names_a_backend() {
    let names = ["Device::flex(", "Device::ndarray(", "Device::wgpu(", "burn::backend::Wgpu", "burn_wgpu::"];
    let mut found = Vec::new();
    for krate in ["nerf-core", "nerf-data", "nerf-run"] {
        for (file, code) in crate_code(krate) {
            for n in names {
                if code.contains(n) {
                    found.push(format!("{}: {n}", file.strip_prefix(repo_root()).unwrap_or(&file).display()));
                }
            }
        }
    }
    assert!(found.is_empty(), "a backend is named outside nerf-cli: {found:?}");
    let backend = std::fs::read_to_string(repo_root().join("nerf-cli/src/backend.rs")).expect("backend.rs");
    assert!(backend.contains("Device::flex("), "the scanner's needle is what nerf-cli writes");
}

#[test]
fn nerf_data_has_no_burn() {
    let manifest = std::fs::read_to_string(repo_root().join("nerf-data/Cargo.toml")).expect("manifest");
    assert!(!manifest.contains("burn"), "nerf-data depends on Burn");
    for (file, code) in crate_code("nerf-data") {
        assert!(!code.contains("burn::"), "{} uses Burn", file.display());
    }
}

#[test]
fn nerf_cli_is_a_thin_layer() {
    let lines: usize =
        crate_code("nerf-cli").iter().map(|(f, _)| std::fs::read_to_string(f).expect("read").lines().count()).sum();
    assert!(lines < 2500, "nerf-cli/src has {lines} lines: move what is not argument parsing to nerf-run");
}

#[test]
fn the_trainers_evaluator_and_exporter_see_methods_only_through_the_registry() {
    let methods = ["NerfModel", "NgpModel", "MpiModel", "ModelKind::Nerf", "ModelKind::Ngp", "ModelKind::Mpi"];
    let mut found = Vec::new();
    for sub in ["train", "eval", "export"] {
        for f in files_under(&repo_root().join("nerf-core/src").join(sub), &["rs"]) {
            let code = code_of(&f);
            // The stereo trainer trains Stereo Magnification's network, not a scene method.
            if f.ends_with("stereo_trainer.rs") {
                continue;
            }
            for m in methods {
                if code.lines().any(|l| l.contains(m) && !l.trim_start().starts_with("//")) {
                    found.push(format!("{}: {m}", f.strip_prefix(repo_root()).unwrap_or(&f).display()));
                }
            }
        }
    }
    assert!(found.is_empty(), "a method named outside models/: {found:?}");
}
