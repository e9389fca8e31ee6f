//! The benchmark-resolution presets (`configs/lego-400.toml`, `configs/lego-800.toml`) on the
//! real lego_400 and lego_800 splits: what their `"auto"` sizes resolve to (pinned: a change to
//! the sizing rule shows here and in docs/results/lego-scale.md's table), and that their whole
//! training run fits this machine's memory by the estimate that refuses a config before it
//! allocates anything.

use nerf_core::config::load_config;
use nerf_core::encoding::SpatialEncodingConfig;
use nerf_core::models::ngp::NgpModelConfig;
use nerf_core::train::memory::training_memory;
use nerf_tests::repo_root;

/// `(levels, log2 table, finest resolution, occupancy grid, marching step, hash rows)` that
/// `preset`'s auto sizes resolve to on its training split, and its estimated training memory.
fn sizes(preset: &str, scene: &str) -> ((usize, u32, usize, usize, f32, usize), f64) {
    // The presets name the data relative to the repository root; tests run in their crate.
    let data = repo_root().join("../shared/data/nerf_synthetic").join(scene);
    let sets = [format!("data.path={:?}", data.to_str().expect("utf-8"))];
    let config = load_config(&repo_root().join("configs").join(preset), &sets).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train split");
    let shape = NgpModelConfig::from_run(&config, &train);
    let SpatialEncodingConfig::Hash(hash) = &shape.field.encoding else { panic!("{preset}: not a hash grid") };
    let rows = hash.table_rows();
    let memory = training_memory(&config, Some(&train), 0).total();
    ((hash.levels, hash.log2_table, hash.finest_resolution, shape.grid_resolution, shape.step, rows), memory)
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn the_scale_presets_resolve_their_auto_sizes_and_fit_in_memory() {
    for (preset, scene, want) in [
        ("lego-400.toml", "lego_400", (12, 19, 1024, 128, 0.011_718_75, 4_245_645)),
        ("lego-800.toml", "lego_800", (13, 19, 2048, 128, 0.011_718_75, 4_941_449)),
    ] {
        let (got, memory) = sizes(preset, scene);
        eprintln!("{preset}: {got:?}, training memory {:.2} GiB", memory / f64::from(1u32 << 30));
        assert_eq!((got.0, got.1, got.2, got.3, got.5), (want.0, want.1, want.2, want.3, want.5), "{preset}");
        assert!((got.4 - want.4).abs() < 1e-6, "{preset}: step {}", got.4);
        // CI's machine has 24 GiB; the estimate must leave room for the OS and the build.
        assert!(memory < 8.0 * f64::from(1u32 << 30), "{preset}: {memory} bytes estimated");
    }
}
