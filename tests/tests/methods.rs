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
        ("configs/quickstart-ngp.toml", &["model.ngp.encoding=\"frequency\"", "model.ngp.frequencies=4"]),
        (
            "configs/quickstart-ngp.toml",
            &["model.ngp.encoding=\"frequency\"", "model.nerfw.appearance_dim=3", "model.nerfw.transient_dim=2"],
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

/// `checkpoint.json`'s `model` as a fit of `configs/quickstart-ngp.toml` wrote it before the
/// ngp field's encoding became a choice (the hash grid its only one, stored as `"hash"`).
const NGP_SHAPE_BEFORE_ENCODINGS: &str = concat!(
    r#"{"kind":"ngp","field":{"hash":{"levels":5,"features":2,"log2_table":15,"base_resolution":16,"#,
    r#""finest_resolution":64,"aabb_min":[-1.0,-1.0,-1.0],"aabb_max":[1.0,1.0,1.0],"#,
    r#""init_scale":0.0001,"seed":0,"kernels":"fused"},"geo_features":15,"density_width":64,"#,
    r#""density_depth":1,"color_width":64,"color_depth":2,"density_activation":"trunc_exp","seed":0,"#,
    r#""nerfw":{"images":0,"appearance_dim":0,"transient_dim":0,"transient_width":64,"#,
    r#""transient_depth":2,"beta_min":0.2,"transient_density_weight":0.01}},"aabb_min":[-1.0,-1.0,"#,
    r#"-1.0],"aabb_max":[1.0,1.0,1.0],"grid_resolution":16,"grid_density_threshold":0.16,"#,
    r#""grid_decay":0.6,"step":0.0625,"max_samples":1024,"early_stop":0.0001,"contraction":"none","#,
    r#""marcher":"auto","sizing":{"box_pixels":32.0,"levels":5,"log2_table":15,"finest_resolution":64,"#,
    r#""grid_resolution":16,"step":0.0625}}"#,
);

#[test]
fn an_ngp_shape_written_before_the_encoding_choice_reads_as_a_hash_grid_and_writes_the_same_bytes() {
    let shape: SceneModelConfig = serde_json::from_str(NGP_SHAPE_BEFORE_ENCODINGS).expect("the old shape reads");
    let SceneModelConfig::Ngp(ngp) = &shape else { panic!("an ngp shape: {shape:?}") };
    let hash = ngp.field.encoding.hash().expect("a hash grid");
    assert_eq!((hash.levels, hash.log2_table, hash.finest_resolution), (5, 15, 64));
    // Byte for byte: the checksum checkpoint.json records for its shape still matches.
    assert_eq!(serde_json::to_string(&shape).expect("json"), NGP_SHAPE_BEFORE_ENCODINGS);
    // And today's quickstart-ngp resolves to that very shape.
    let (config, train) = preset("configs/quickstart-ngp.toml", &[]);
    let SceneModelConfig::Ngp(now) = SceneModelConfig::from_run(&config, &train) else { panic!("ngp") };
    assert_eq!(&now, ngp);
    // A frequency-encoded shape round-trips under its own key.
    let (config, train) = preset("configs/quickstart-ngp.toml", &["model.ngp.encoding=\"frequency\""]);
    let freq = SceneModelConfig::from_run(&config, &train);
    let json = serde_json::to_value(&freq).expect("json");
    assert_eq!(freq.kind(), ModelKind::Ngp);
    assert!(json["field"]["frequency"]["frequencies"] == 10 && json["field"].get("hash").is_none(), "{json}");
    let back: SceneModelConfig = serde_json::from_value(json.clone()).expect("back");
    assert_eq!(serde_json::to_value(&back).expect("json"), json);
}

#[test]
fn each_method_picks_its_optimiser_settings() {
    let (mut config, _) = preset("configs/quickstart-ngp.toml", &SMALL);
    config.model.kernels = Kernels::Fused;
    let ngp = SceneModelConfig::adam(&config);
    assert_eq!(ngp, AdamSettings { beta_1: 0.9, beta_2: 0.99, epsilon: 1e-15, kernels: Kernels::Fused, lazy: false });
    config.model.kind = ModelKind::Nerf;
    config.model.kernels = Kernels::Tensor;
    assert_eq!(SceneModelConfig::adam(&config), AdamSettings::default());
    config.model.kind = ModelKind::Mpi;
    config.model.kernels = Kernels::Fused;
    assert_eq!(SceneModelConfig::adam(&config).kernels, Kernels::Tensor, "the MPI trains on tensor ops");
    config.model.kind = ModelKind::Mlp;
    assert_eq!(SceneModelConfig::adam(&config), AdamSettings::default(), "the image fit: Burn's defaults");
}

#[test]
fn a_resume_compares_the_stored_shape_with_the_methods_resume_shape() {
    use nerf_cli::run::resume::shape_differences;
    let (config, train) = preset("configs/quickstart-ngp.toml", &SMALL);
    let shape = SceneModelConfig::from_run(&config, &train);
    // The default resume shape is the config's: the same shape resumes, a grown one does not.
    assert_eq!(serde_json::to_value(shape.resume_shape(&shape)).ok(), serde_json::to_value(&shape).ok());
    assert!(shape_differences(&shape, &config, &train).is_empty());
    let SceneModelConfig::Ngp(mut grown) = shape.clone() else { panic!("ngp") };
    grown.grid_resolution *= 2;
    let grown = SceneModelConfig::Ngp(grown);
    let differences = shape_differences(&grown, &config, &train);
    assert!(differences.len() == 1 && differences[0].starts_with("grid_resolution: "), "{differences:?}");
    // Another method's checkpoint differs in its kind.
    let (nerf, _) = preset("configs/quickstart.toml", &SMALL);
    let other = SceneModelConfig::from_run(&nerf, &train);
    assert!(shape_differences(&other, &config, &train).iter().any(|d| d.starts_with("kind: ")));
}
