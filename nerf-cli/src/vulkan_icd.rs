// Whether the Vulkan loader can find a driver: `include!`d by `backend.rs` (which refuses
// wgpu's slow GL fallback without one) and by `tests/skips.rs` (the test crates' build scripts,
// which skip the wgpu tests without one), so both look in the same places. Plain `std` only.

/// Whether the Vulkan loader can find a driver manifest (an ICD), where it looks on Linux: the
/// files `VK_DRIVER_FILES` or `VK_ICD_FILENAMES` name when set (they replace the search), else
/// `vulkan/icd.d` under `XDG_CONFIG_HOME`, `/etc`, `XDG_DATA_HOME`, `XDG_DATA_DIRS`, `/usr/share`
/// and `/usr/local/share`.
pub(crate) fn vulkan_driver_present() -> bool {
    for var in ["VK_DRIVER_FILES", "VK_ICD_FILENAMES"] {
        if let Some(list) = std::env::var_os(var).filter(|v| !v.is_empty()) {
            return std::env::split_paths(&list).any(|p| p.is_file() || has_manifest(&p));
        }
    }
    let home = std::env::var_os("HOME").map(std::path::PathBuf::from);
    let mut dirs: Vec<std::path::PathBuf> = Vec::new();
    let xdg = |var: &str, fallback: Option<std::path::PathBuf>| {
        std::env::var_os(var).map(std::path::PathBuf::from).or(fallback)
    };
    dirs.extend(xdg("XDG_CONFIG_HOME", home.as_ref().map(|h| h.join(".config"))));
    dirs.push("/etc/xdg".into());
    dirs.push("/etc".into());
    dirs.extend(xdg("XDG_DATA_HOME", home.as_ref().map(|h| h.join(".local/share"))));
    if let Some(list) = std::env::var_os("XDG_DATA_DIRS") {
        dirs.extend(std::env::split_paths(&list));
    }
    dirs.extend(["/usr/local/share".into(), "/usr/share".into()]);
    dirs.iter().any(|d| has_manifest(&d.join("vulkan/icd.d")))
}

fn has_manifest(dir: &std::path::Path) -> bool {
    std::fs::read_dir(dir)
        .is_ok_and(|entries| entries.flatten().any(|e| e.path().extension().is_some_and(|x| x == "json")))
}
