//! The scene methods behind their two traits (`nerf_core::models::method`): each method's
//! parameter count, computed from its resolved shape before anything is built (the memory
//! estimate a run is refused by), equals `Module::num_params` of the module it builds; the
//! registry resolves each `model.kind` to its method and round-trips the checkpoint tag; the
//! optimiser settings are each method's own.

use burn::prelude::*;
use nerf_core::config::{ModelKind, load_config};
use nerf_core::kernels::Kernels;
use nerf_core::models::{AdamSettings, SceneModelConfig};
use nerf_data::{SceneSplit, Split, load_split};
use nerf_tests::repo_root;

/// The config of preset `preset` with `sets`, and its (small) training split.
fn preset(preset: &str, sets: &[&str]) -> (nerf_core::config::RunConfig, SceneSplit) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let config = load_config(&repo_root().join(preset), &sets).expect("preset").config;
    let train = load_split(&config.data, Split::Train).expect("train");
    (config, train)
}

/// The procedural scene at 16² with a few views: enough cameras for every "auto" size.
const SMALL: [&str; 3] = ["data.image_size=16", "data.views=4", "data.val_views=1"];

#[test]
fn each_methods_parameter_count_from_its_shape_is_the_built_modules() {
    let cases: &[(&str, &[&str])] = &[
        ("configs/quickstart.toml", &[]),
        ("configs/quickstart.toml", &["model.nerf.fine_samples=32", "model.nerf.skips=[]"]),
        (
            "configs/quickstart.toml",
            &["model.nerf.fine_samples=8", "model.nerf.depth=5", "model.nerf.skips=[1, 4]", "model.nerf.color_width=7"],
        ),
        ("configs/quickstart-ngp.toml", &[]),
        ("configs/quickstart-ngp.toml", &["model.ngp.density_depth=2", "model.ngp.color_depth=1"]),
        (
            "configs/quickstart-ngp.toml",
            &["model.nerfw.appearance_dim=6", "model.nerfw.transient_dim=5", "model.nerfw.transient_depth=2"],
        ),
        ("configs/quickstart.toml", &["model.kind=\"mpi\"", "model.mpi.planes=5"]),
    ];
    let device = Device::flex();
    for (file, sets) in cases {
        let (config, train) = preset(file, &[&SMALL[..], sets].concat());
        let shape = SceneModelConfig::from_run(&config, &train);
        assert_eq!(shape.kind(), config.model.kind, "{file} {sets:?}");
        let built = shape.init(&device).num_params();
        assert_eq!(shape.num_params(), built, "{file} {sets:?}: the shape's count against the built module's");
        assert!(built > 0);
    }
}

#[test]
fn the_registry_resolves_each_kind_and_round_trips_the_checkpoint_tag() {
    for (file, sets, kind, tag) in [
        ("configs/quickstart.toml", vec![], ModelKind::Nerf, "nerf"),
        ("configs/quickstart-ngp.toml", vec![], ModelKind::Ngp, "ngp"),
        ("configs/quickstart.toml", vec!["model.kind=\"mpi\""], ModelKind::Mpi, "mpi"),
    ] {
        let (config, train) = preset(file, &[&SMALL[..], &sets].concat());
        let shape = SceneModelConfig::from_run(&config, &train);
        assert_eq!(shape.kind(), kind);
        let json = serde_json::to_value(&shape).expect("json");
        assert_eq!(json["kind"], tag, "the checkpoint's kind tag");
        let back: SceneModelConfig = serde_json::from_value(json).expect("read back");
        assert_eq!(back.kind(), kind);
        // The built model reports the shape it was built from.
        let model = shape.init(&Device::flex());
        assert_eq!(serde_json::to_value(model.config()).ok(), serde_json::to_value(&shape).ok());
    }
}

#[test]
fn each_method_picks_its_optimiser_settings() {
    let (mut config, _) = preset("configs/quickstart-ngp.toml", &SMALL);
    config.model.kernels = Kernels::Fused;
    let ngp = SceneModelConfig::adam(&config);
    assert_eq!(ngp, AdamSettings { beta_1: 0.9, beta_2: 0.99, epsilon: 1e-15, kernels: Kernels::Fused });
    config.model.kind = ModelKind::Nerf;
    config.model.kernels = Kernels::Tensor;
    assert_eq!(SceneModelConfig::adam(&config), AdamSettings::default());
    config.model.kind = ModelKind::Mpi;
    config.model.kernels = Kernels::Fused;
    assert_eq!(SceneModelConfig::adam(&config).kernels, Kernels::Tensor, "the MPI trains on tensor ops");
    config.model.kind = ModelKind::Mlp;
    assert_eq!(SceneModelConfig::adam(&config), AdamSettings::default(), "the image fit: Burn's defaults");
}
