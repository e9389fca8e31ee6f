//! The benchmark-resolution presets (`configs/lego-400.toml`, `configs/lego-800.toml`) on the
//! real lego_400 and lego_800 splits: what their `"auto"` sizes resolve to (pinned: a change to
//! the sizing rule shows here and in docs/results/lego-scale.md's table), and that their whole
//! training run fits this machine's memory by the estimate that refuses a config before it
//! allocates anything; then both presets, unchanged but for a reduced size, on wgpu against
//! flex.

use std::ops::ControlFlow;

use nerf_core::config::{Backend, load_config};
use nerf_core::encoding::SpatialEncodingConfig;
use nerf_core::models::ngp::NgpModelConfig;
use nerf_core::train::memory::training_memory;
use nerf_core::train::{SceneEvent, fit_scene};
use nerf_tests::{repo_root, require_wgpu};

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

/// `preset` unchanged but for its data (lego_100: the reduced size), 3 steps and no timed
/// validation, fitted on `backend`: the losses of its steps, its parameter count and its final
/// validation PSNR (one val view).
fn reduced_fit(preset: &str, backend: Backend) -> (Vec<f64>, usize, f64) {
    let data = repo_root().join("../shared/data/nerf_synthetic/lego_100");
    let sets = [
        format!("data.path={:?}", data.to_str().expect("utf-8")),
        "train.steps=3".to_string(),
        "train.max_seconds=0".to_string(),
        "eval.at_seconds=[]".to_string(),
        "eval.val_images=1".to_string(),
    ];
    let config = load_config(&repo_root().join("configs").join(preset), &sets).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train split");
    let val = nerf_data::load_split(&config.data, nerf_data::Split::Val).expect("val split");
    let mut losses = Vec::new();
    let device = nerf_cli::backend::device(backend);
    let fit = fit_scene(&config, &train, Some(&val), &device, None, &mut |e: SceneEvent<'_>| {
        if let SceneEvent::Step(report) = e {
            losses.push(report.loss);
        }
        ControlFlow::Continue(())
    })
    .expect("fit");
    (losses, fit.params, fit.final_psnr)
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn the_scale_presets_run_unchanged_on_wgpu_at_a_reduced_size() {
    require_wgpu("the_scale_presets_run_unchanged_on_wgpu_at_a_reduced_size");
    // The oracle is the same fit on flex: the first step's loss is the initial model's (a
    // forward pass: tight), the later ones and the PSNR drift with float order (loose).
    for preset in ["lego-400.toml", "lego-800.toml"] {
        let (flex, wgpu) = (reduced_fit(preset, Backend::Flex), reduced_fit(preset, Backend::Wgpu));
        eprintln!("{preset}: flex {flex:?}, wgpu {wgpu:?}");
        assert_eq!(flex.1, wgpu.1, "{preset}: parameters");
        assert_eq!((flex.0.len(), wgpu.0.len()), (2, 2), "{preset}: steps 1 and 3 reported");
        assert!((flex.0[0] - wgpu.0[0]).abs() <= 1e-4 * flex.0[0], "{preset}: step 1 loss");
        assert!(wgpu.0[1] < wgpu.0[0], "{preset}: the wgpu fit lowers its loss");
        assert!((flex.2 - wgpu.2).abs() < 0.5, "{preset}: val PSNR {} on flex, {} on wgpu", flex.2, wgpu.2);
    }
}
