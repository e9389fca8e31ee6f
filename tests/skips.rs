// Shared by `tests/build.rs` and `nerf-cli/build.rs` (`include!`d): decides, when the test
// crates are built, which environment-dependent tests this machine cannot run, and tells the
// compiler by cfg flags, so those tests are `#[ignore]`d with a reason. `cargo test` then
// lists every skip by name and counts them in its summary ("N ignored"), instead of a message
// on stderr that a passing run hides.
//
// - `nerf_no_wgpu`: no Vulkan driver manifest where the Vulkan loader looks on Linux (the
//   detector of `nerf-cli/src/vulkan_icd.rs`, which `nerf-cli` refuses wgpu's GL fallback by);
//   macOS (Metal) and Windows (DX12) are assumed to have one.
// - `nerf_no_data`: `../shared/data` is absent beside the checkout.
// - `nerf_no_fonts`: DejaVu Sans (the bench charts' font) is absent.
// - `nerf_no_plyfile`: `python3 -c "import plyfile"` fails (the exports' independent PLY
//   reader: `pip install plyfile`).
// - `nerf_no_browser`: neither `chromium-headless-shell` nor `chromium` is on the PATH (the
//   viewer's browser test: `apt-get install chromium-headless-shell`).
// - `nerf_no_colmap`: `colmap` or `ffmpeg` is not on the PATH (`nerf-cli process`'s tests
//   run the real programs: `apt-get install colmap ffmpeg`).
//
// `NERF_REQUIRE_WGPU=1`, `NERF_REQUIRE_DATA=1`, `NERF_REQUIRE_FONTS=1`,
// `NERF_REQUIRE_PLYFILE=1`, `NERF_REQUIRE_BROWSER=1` and `NERF_REQUIRE_COLMAP=1` (set by `.ci/run`)
// never skip: the tests run and fail where the machine lacks what they need. The decision is
// made when the crate builds; after installing a driver or fetching the data, rebuild with
// `touch tests/build.rs nerf-cli/build.rs`.

use std::path::Path;

fn required(var: &str) -> bool {
    std::env::var(var).as_deref() == Ok("1")
}

// `vulkan_driver_present`: the detector `nerf-cli/src/backend.rs` refuses GL by.
include!("../nerf-cli/src/vulkan_icd.rs");

fn detect_skips(repo_root: &Path) {
    let flags =
        ["nerf_no_wgpu", "nerf_no_data", "nerf_no_fonts", "nerf_no_plyfile", "nerf_no_browser", "nerf_no_colmap"];
    for flag in flags {
        println!("cargo::rustc-check-cfg=cfg({flag})");
    }
    for var in [
        "NERF_REQUIRE_WGPU",
        "NERF_REQUIRE_DATA",
        "NERF_REQUIRE_FONTS",
        "NERF_REQUIRE_PLYFILE",
        "NERF_REQUIRE_BROWSER",
        "NERF_REQUIRE_COLMAP",
        "VK_ICD_FILENAMES",
        "VK_DRIVER_FILES",
    ] {
        println!("cargo::rerun-if-env-changed={var}");
    }
    println!("cargo::rerun-if-changed={}", repo_root.join("nerf-cli/src/vulkan_icd.rs").display());
    for var in ["HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_DATA_DIRS"] {
        println!("cargo::rerun-if-env-changed={var}");
    }
    let vulkan = vulkan_driver_present();
    let native = matches!(std::env::var("CARGO_CFG_TARGET_OS").as_deref(), Ok("macos" | "windows"));
    if !(vulkan || native || required("NERF_REQUIRE_WGPU")) {
        println!("cargo::rustc-cfg=nerf_no_wgpu");
    }
    if !(repo_root.join("../shared/data").is_dir() || required("NERF_REQUIRE_DATA")) {
        println!("cargo::rustc-cfg=nerf_no_data");
    }
    let fonts = ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf", "/usr/share/fonts/dejavu/DejaVuSans.ttf"];
    if !(fonts.iter().any(|f| Path::new(f).is_file()) || required("NERF_REQUIRE_FONTS")) {
        println!("cargo::rustc-cfg=nerf_no_fonts");
    }
    let plyfile = std::process::Command::new("python3")
        .args(["-c", "import plyfile"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !(plyfile || required("NERF_REQUIRE_PLYFILE")) {
        println!("cargo::rustc-cfg=nerf_no_plyfile");
    }
    let on_path = |name: &str| {
        std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(name).is_file()))
    };
    let browser = on_path("chromium-headless-shell") || on_path("chromium");
    if !(browser || required("NERF_REQUIRE_BROWSER")) {
        println!("cargo::rustc-cfg=nerf_no_browser");
    }
    if !((on_path("colmap") && on_path("ffmpeg")) || required("NERF_REQUIRE_COLMAP")) {
        println!("cargo::rustc-cfg=nerf_no_colmap");
    }
}
