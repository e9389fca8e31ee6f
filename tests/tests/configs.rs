//! (c) Every preset parses; unknown keys, wrong types and bad backends give the documented errors;
//! the key reference names every key of the schema.

use nerf_core::config::{ConfigError, RunConfig, load_config, load_config_str};
use nerf_tests::repo_root;

#[test]
fn every_file_in_configs_parses() {
    let dir = repo_root().join("configs");
    let mut count = 0;
    let mut stack = vec![dir];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("configs/ readable") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                if path.file_name().is_some_and(|n| n == "bench" || n == "sweeps") {
                    continue; // bench and sweep suites, checked below
                }
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "toml") {
                load_config(&path, &[]).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                count += 1;
            }
        }
    }
    assert!(count >= 4, "expected the presets, found {count}");
}

#[test]
fn the_image_experiment_halves_differ_only_in_the_encoding() {
    let root = repo_root().join("configs");
    let pe = load_config(&root.join("image-pe.toml"), &[]).expect("pe").config;
    let mut naive = load_config(&root.join("image-naive.toml"), &[]).expect("naive").config;
    assert_ne!(pe.model.encoding.kind, naive.model.encoding.kind);
    naive.model.encoding = pe.model.encoding.clone();
    assert_eq!(pe, naive);
}

#[test]
fn documented_errors() {
    let e = load_config_str("[model]\nwidht = 64\n", "u.toml", &[]).expect_err("unknown");
    assert!(matches!(e, ConfigError::UnknownKey { .. }));
    assert_eq!(e.to_string(), "u.toml line 2: unknown key `model.widht`; did you mean `model.width`?");

    let e = load_config_str("[train]\nlr = \"fast\"\n", "t.toml", &[]).expect_err("type");
    assert!(matches!(e, ConfigError::WrongType { .. }));
    assert!(
        e.to_string().starts_with("t.toml line 2: wrong type for `train.lr`: invalid type: string \"fast\""),
        "{e}"
    );

    let e = load_config_str("backend = \"cuda\"\n", "b.toml", &[]).expect_err("backend");
    assert!(matches!(e, ConfigError::WrongType { .. }));
    assert_eq!(
        e.to_string(),
        "b.toml line 1: wrong type for `backend`: unknown variant `cuda`, expected one of `flex`, `ndarray`, `wgpu`"
    );

    // The positional encoding's implementation key, added with the fused op.
    let e = load_config_str("[model]\nkernels = \"cuda\"\n", "k.toml", &[]).expect_err("kernels");
    assert!(matches!(e, ConfigError::WrongType { .. }));
    assert_eq!(
        e.to_string(),
        "k.toml line 2: wrong type for `model.kernels`: unknown variant `cuda`, expected `fused` or `tensor`"
    );
}

/// Each `(extra, key, needle)`: `base` + `extra` is refused as invalid, naming `key`, with a
/// message containing `needle`.
fn assert_invalid(base: &str, cases: &[(&str, &str, &str)]) {
    for (extra, key, needle) in cases {
        let e = load_config_str(&format!("{base}{extra}"), "case.toml", &[]).expect_err(extra);
        assert!(matches!(e, ConfigError::Invalid { .. }), "{extra}: {e}");
        let text = e.to_string();
        assert!(text.contains(key) && text.contains(needle), "{extra}: {text}");
    }
}

#[test]
fn ngp_values_are_checked_naming_the_key() {
    let ngp = "[data]\nkind = \"procedural\"\n[train]\nbatch_size = 64\n[model]\nkind = \"ngp\"\n";
    let cases = [
        ("[model.ngp]\naabb = [1.0, 0.0, 0.0, 0.0, 1.0, 1.0]\n", "`model.ngp.aabb`", "with min < max"),
        ("[model.ngp]\naabb = [1.0, 2.0]\n", "`model.ngp.aabb`", "must be []"),
        ("[model.ngp]\ngrid_decay = 0.0\n", "`model.ngp.grid_decay`", "must lie in (0, 1]"),
        ("[model.ngp]\nlog2_table = 30\n", "`model.ngp.log2_table`", "must lie in 10..=24"),
        ("[model.ngp]\nlevels = 40\n", "`model.ngp.levels`", "at most 32"),
        ("[model.ngp]\nfinest_resolution = 8\n", "`model.ngp.finest_resolution`", "at least 16"),
        ("[model.ngp]\nearly_stop = 1.0\n", "`model.ngp.early_stop`", "must lie in [0, 1)"),
        ("[model.ngp]\ngrid_fraction = 2.0\n", "`model.ngp.grid_fraction`", "must lie in [0, 1]"),
    ];
    assert_invalid(ngp, &cases);
    // The clock schedule: finite and ≥ 0, and only where the scene fit reads it.
    let e = load_config_str(ngp, "case.toml", &["train.lr_decay_seconds=-1.0".to_owned()]).expect_err("negative");
    assert!(e.to_string().contains("`train.lr_decay_seconds`") && e.to_string().contains("finite number ≥ 0"), "{e}");
    let image = "[data]\nkind = \"image\"\n[model]\nkind = \"mlp\"\n[train]\nlr_decay_seconds = 60.0\n";
    let e = load_config_str(image, "case.toml", &[]).expect_err("image fit");
    assert!(e.to_string().contains("`train.lr_decay_seconds`") && e.to_string().contains("\"mlp\""), "{e}");
    // The lazy Adam step is the fused op's: refused on the tensor path.
    let sets = ["model.kernels=\"tensor\"".to_owned()];
    let e = load_config_str(&format!("{ngp}[model.ngp]\nlazy_adam = true\n"), "case.toml", &sets).expect_err("lazy");
    assert!(e.to_string().contains("`model.ngp.lazy_adam`") && e.to_string().contains("needs model.kernels"), "{e}");
    let pose = [
        ("[train.pose]\nenabled = true\nlr = 0.0\n", "`train.pose.lr`", "must be a finite number > 0"),
        ("[train.pose]\nenabled = true\nlr_decay_steps = 0\n", "`train.pose.lr_decay_steps`", "at least 1"),
        (
            "[train.pose]\nenabled = true\n[model.ngp]\nencoding = \"frequency\"\n",
            "`train.pose.enabled`",
            "through the hash grid",
        ),
        ("[train.pose]\nenabled = true\n[model.nerfw]\ntransient_dim = 8\n", "`train.pose.enabled`", "transient"),
        ("[data.pose_noise]\nrotation_deg = 200.0\n", "`data.pose_noise.rotation_deg`", "[0, 180]"),
        ("[data.pose_noise]\ntranslation = -1.0\n", "`data.pose_noise.translation`", "≥ 0"),
    ];
    assert_invalid(ngp, &pose);
    let nerf = "[data]\nkind = \"procedural\"\n[model]\nkind = \"nerf\"\n[train.pose]\nenabled = true\n";
    assert_invalid(nerf, &[("", "`train.pose.enabled`", "built on the ngp model")]);
    let e = load_config_str(ngp, "n.toml", &["train.precrop_fraction=0.0".into()]).expect_err("precrop");
    assert!(e.to_string().contains("`train.precrop_fraction`") && e.to_string().contains("must lie in (0, 1]"), "{e}");
    let e = load_config_str(&format!("{ngp}[model.ngp]\nlevels = \"many\"\n"), "n.toml", &[]).expect_err("type");
    assert!(matches!(e, ConfigError::WrongType { .. }), "{e}");
    assert!(e.to_string().contains("`model.ngp.levels`") && e.to_string().contains("\"auto\" or a number"), "{e}");
    load_config_str(&format!("{ngp}[model.ngp]\nlevels = \"auto\"\nstep = 0.05\n"), "n.toml", &[])
        .expect("auto and a number both parse");
}

#[test]
fn the_scene_contraction_is_refused_in_ndc_and_named_when_unknown() {
    let llff = "[data]\nkind = \"llff\"\npath = \"x\"\n[train]\nbatch_size = 64\n[model]\nkind = \"ngp\"\n\
                [model.ngp]\ncontraction = \"mipnerf360\"\n";
    assert_invalid(llff, &[("", "`model.ngp.contraction`", "set data.ndc = false")]);
    let ok = load_config_str(llff, "c.toml", &["data.ndc=false".into()]).expect("LLFF in world space");
    assert_eq!(ok.config.model.ngp.contraction, nerf_core::config::ngp::Contraction::Mipnerf360);
    let e = load_config_str(&llff.replace("mipnerf360", "sphere"), "c.toml", &[]).expect_err("unknown");
    assert!(matches!(e, ConfigError::WrongType { .. }) && e.to_string().contains("`mipnerf360`"), "{e}");
}

#[test]
fn the_device_marcher_is_refused_where_it_cannot_march_saying_why() {
    let ngp = "[data]\nkind = \"procedural\"\n[train]\nbatch_size = 64\n[model]\nkind = \"ngp\"\n";
    let device = "[model.ngp]\nmarcher = \"device\"\n";
    let cases = [
        ("kernels = \"tensor\"\n", "set model.kernels = \"fused\""),
        ("contraction = \"mipnerf360\"\n", "set model.ngp.contraction = \"none\""),
        ("[model.nerfw]\ntransient_dim = 8\n", "set model.nerfw.transient_dim = 0"),
    ];
    for (extra, needle) in cases {
        assert_invalid(&format!("{ngp}{device}"), &[(extra, "`model.ngp.marcher`", needle)]);
        // `auto` marches on the host there instead.
        let auto = format!("{ngp}{}{extra}", device.replace("device", "auto"));
        load_config_str(&auto, "m.toml", &[]).expect("auto falls back to the host marcher");
    }
    let ok = load_config_str(&format!("{ngp}{device}"), "m.toml", &[]).expect("device marcher");
    assert_eq!(ok.config.model.ngp.marcher, nerf_core::config::ngp::Marcher::Device);
    let e = load_config_str(&format!("{ngp}[model.ngp]\nmarcher = \"gpu\"\n"), "m.toml", &[]).expect_err("unknown");
    let named = e.to_string().contains("one of `auto`, `host`, `device`");
    assert!(matches!(e, ConfigError::WrongType { .. }) && named, "{e}");
}

#[test]
fn cone_stepping_and_the_distortion_loss_are_refused_where_they_cannot_run() {
    let ngp = "[data]\nkind = \"procedural\"\n[train]\nbatch_size = 64\n[model]\nkind = \"ngp\"\n[model.ngp]\n";
    assert_invalid(
        ngp,
        &[
            ("cone_angle = 0.004\n", "`model.ngp.cone_angle`", "set model.ngp.contraction = \"mipnerf360\""),
            ("contraction = \"mipnerf360\"\ncone_angle = 2.0\n", "`model.ngp.cone_angle`", "[0, 1]"),
            ("distortion = -0.1\n", "`model.ngp.distortion`", "finite weight ≥ 0"),
            ("distortion = 0.01\nmarcher = \"device\"\n", "`model.ngp.marcher`", "set model.ngp.distortion = 0"),
        ],
    );
    let ok = load_config_str(
        &format!("{ngp}contraction = \"mipnerf360\"\ncone_angle = 0.004\ndistortion = 0.01\ncull_unseen = false\n"),
        "c.toml",
        &[],
    )
    .expect("an unbounded scene takes both");
    let n = &ok.config.model.ngp;
    assert!((n.cone_angle - 0.004).abs() < 1e-9 && (n.distortion - 0.01).abs() < 1e-9 && !n.cull_unseen);
}

#[test]
fn a_scene_model_without_a_batch_size_says_why_it_needs_one() {
    // The default 0 means "every pixel", which is right for an image fit and meaningless for
    // a scene: the error says so instead of "0 must be at least 1".
    let e = load_config_str("[data]\nkind = \"procedural\"\n[model]\nkind = \"ngp\"\n", "s.toml", &[])
        .expect_err("no batch size");
    assert_eq!(e.key(), Some("train.batch_size"));
    let text = e.to_string();
    assert!(text.starts_with("default:") && text.contains("every pixel") && text.contains("ngp model"), "{text}");
    load_config_str("", "i.toml", &[]).expect("an image fit takes every pixel by default");
}

#[test]
fn wild_values_are_checked_naming_the_key() {
    let ngp = "[data]\nkind = \"procedural\"\n[train]\nbatch_size = 64\n[model]\nkind = \"ngp\"\n";
    let cases = [
        ("[model.nerfw]\ntransient_dim = 4\nbeta_min = 0.0\n", "`model.nerfw.beta_min`", "finite number > 0"),
        (
            "[model.nerfw]\ntransient_dim = 4\ntransient_density_weight = -1.0\n",
            "`model.nerfw.transient_density_weight`",
            "≥ 0",
        ),
        ("[model.nerfw]\ntransient_dim = 4\ntransient_width = 0\n", "`model.nerfw.transient_width`", "at least 1"),
        (
            "[data.wild]\nenabled = true\noccluded_fraction = 1.5\n",
            "`data.wild.occluded_fraction`",
            "must lie in [0, 1]",
        ),
        ("[data.wild]\nenabled = true\noccluder_size = [0.3, 0.1]\n", "`data.wild.occluder_size`", "0 < min ≤ max ≤ 1"),
        ("[data.wild]\nenabled = true\ntone = -0.5\n", "`data.wild.tone`", "≥ 0"),
        ("[eval]\nappearance = \"left-half\"\nappearance_rays = 0\n", "`eval.appearance_rays`", "at least 1"),
        ("[eval]\nappearance = \"left-half\"\nappearance_lr = 0.0\n", "`eval.appearance_lr`", "finite number > 0"),
        ("[data.wild]\nenabled = true\nmax_occluders = 0\n", "`data.wild.max_occluders`", "at least 1"),
        ("[data.wild]\nenabled = true\nexposure_stops = -1.0\n", "`data.wild.exposure_stops`", "≥ 0"),
        ("[model.nerfw]\ntransient_dim = 4\ntransient_depth = 0\n", "`model.nerfw.transient_depth`", "at least 1"),
    ];
    assert_invalid(ngp, &cases);
    // Latents exist on the ngp model only.
    let nerf = "[data]\nkind = \"procedural\"\n[train]\nbatch_size = 64\n\
                [model]\nkind = \"nerf\"\n[model.nerfw]\ntransient_dim = 4\n";
    let e = load_config_str(nerf, "w.toml", &[]).expect_err("nerf + transient");
    assert!(
        e.to_string().contains("`model.nerfw.transient_dim`") && e.to_string().contains("model.kind = \"ngp\""),
        "{e}"
    );
    let e = load_config_str(ngp, "w.toml", &["eval.appearance=\"right-half\"".into()]).expect_err("bad protocol");
    assert!(e.to_string().contains("eval.appearance"), "{e}");
    load_config_str(
        &format!("{ngp}[data.wild]\nenabled = true\n[model.nerfw]\nappearance_dim = 8\ntransient_dim = 8\n"),
        "w.toml",
        &[],
    )
    .expect("a valid NeRF-W config");
}

#[test]
fn mpi_values_are_checked_naming_the_key() {
    let mpi = "[data]\nkind = \"procedural\"\n[train]\nbatch_size = 64\n[model]\nkind = \"mpi\"\n";
    let cases = [
        ("[model.mpi]\nplanes = 1\n", "`model.mpi.planes`", "at least 2"),
        ("[model.mpi]\nwidth = 1\n", "`model.mpi.width`", "at least 2"),
        ("[model.mpi]\nheight = 0\n", "`model.mpi.height`", "at least 2"),
        ("[model.mpi]\npadding = -0.1\n", "`model.mpi.padding`", "must lie in [0, 2]"),
        ("[model.mpi]\nnear = 0.0\n", "`model.mpi.near`", "finite number > 0"),
        ("[model.mpi]\nfar = -1.0\n", "`model.mpi.far`", "must be > 0"),
        ("[model.mpi]\nnear = 2.0\nfar = 1.0\n", "`model.mpi.far`", "beyond model.mpi.near"),
        ("[model.mpi]\ntv_weight = -1.0\n", "`model.mpi.tv_weight`", "≥ 0"),
    ];
    assert_invalid(mpi, &cases);
    let e = load_config_str(mpi, "m.toml", &["data.holdout_outer=3".into()])
        .expect_err("outer split on a procedural scene");
    assert!(
        matches!(e, ConfigError::Invalid { .. })
            && e.to_string().contains("`data.holdout_outer`")
            && e.to_string().contains("for LLFF scenes"),
        "{e}"
    );
    let e = load_config_str(mpi, "m.toml", &["data.kind=\"llff\"".into(), "data.sky=true".into()])
        .expect_err("a sky around a capture");
    assert!(
        matches!(e, ConfigError::Invalid { .. })
            && e.to_string().contains("`data.sky`")
            && e.to_string().contains("data.kind is \"llff\""),
        "{e}"
    );
    load_config_str(mpi, "m.toml", &["data.sky=true".into()]).expect("the sky around the procedural scene");
    let e = load_config_str(&format!("{mpi}[model.mpi]\ncompositing = \"under\"\n"), "m.toml", &[])
        .expect_err("unknown compositing");
    assert!(e.to_string().contains("model.mpi.compositing"), "{e}");
    let ok = load_config_str(
        &format!("{mpi}[model.mpi]\nplanes = 8\nwidth = 64\nnear = 1.0\nfar = 10.0\ncompositing = \"volume\"\n"),
        "m.toml",
        &[],
    )
    .expect("a valid MPI config");
    assert_eq!(ok.config.model.mpi.compositing, nerf_core::models::mpi::Compositing::Volume);
}

#[test]
fn the_reference_names_every_key() {
    let doc = std::fs::read_to_string(repo_root().join("configs/README.md")).expect("configs/README.md");
    fn keys(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            match v {
                toml::Value::Table(sub) => keys(sub, &p, out),
                _ => out.push(p),
            }
        }
    }
    let mut all = Vec::new();
    keys(&toml::Table::try_from(RunConfig::default()).expect("table"), "", &mut all);
    assert!(all.len() > 15);
    for k in all {
        assert!(doc.contains(&format!("| `{k}` |")), "configs/README.md does not document `{k}`");
    }
}

#[test]
fn every_bench_suite_parses_and_its_runs_resolve() {
    let dir = repo_root().join("configs/bench");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).expect("configs/bench") {
        let path = entry.expect("entry").path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let suite = nerf_cli::load_suite(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        for run in &suite.runs {
            let config = dir.join(&run.config);
            load_config(&config, &run.set).unwrap_or_else(|e| panic!("{} run `{}`: {e}", path.display(), run.label));
            if let Some(script) = &run.reference {
                assert!(
                    dir.join(script).is_file(),
                    "{} run `{}`: no reference script {script}",
                    path.display(),
                    run.label
                );
            }
        }
        count += 1;
    }
    assert!(count >= 3, "expected the image, lego_100_cpu and fern_cpu suites");
}

#[test]
fn every_sweep_suite_expands_into_runs_that_resolve() {
    use nerf_cli::sweep::suite::{load_sweep_suite, plan};
    let dir = repo_root().join("configs/sweeps");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("configs/sweeps") {
        let path = entry.expect("entry").path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let suite = load_sweep_suite(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        // Planning resolves every task's config with its grid values and seed.
        let plan = plan(&suite, &path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        let cells: usize = suite.runs.iter().map(|r| r.grid.values().map(Vec::len).product::<usize>()).sum();
        assert!(plan.tasks.len() >= 8 * cells, "{}: at least 8 seeds per cell", path.display());
        names.push(suite.name);
    }
    names.sort();
    assert_eq!(
        names,
        [
            "captures",
            "image",
            "mpi_fern",
            "nerf_lego_100",
            "nerf_lego_100_collapse",
            "ngp_lego_100",
            "sky_ngp",
            "wild_lego_100"
        ]
    );
}

#[test]
fn the_old_model_wild_table_is_read_as_model_nerfw_with_a_warning() {
    let base = "[train]\nbatch_size = 64\n[data]\nkind = \"procedural\"\n[model]\nkind = \"ngp\"\n";
    let old =
        load_config_str(&format!("{base}[model.wild]\nappearance_dim = 8\n"), "old.toml", &[]).expect("old name loads");
    assert_eq!(old.config.model.nerfw.appearance_dim, 8);
    assert_eq!(old.warnings.len(), 1, "{:?}", old.warnings);
    assert!(
        old.warnings[0].contains("old.toml line 7") && old.warnings[0].contains("`model.nerfw`"),
        "{:?}",
        old.warnings
    );
    assert!(
        old.to_toml().contains("[model.nerfw]") && !old.to_toml().contains("[model.wild]"),
        "written under the new name"
    );
    let set = load_config_str(base, "s.toml", &["model.wild.beta_min=0.3".into()]).expect("old --set");
    assert_eq!(set.config.model.nerfw.beta_min, 0.3);
    assert!(set.warnings.iter().any(|w| w.contains("--set model.wild.beta_min=0.3")), "{:?}", set.warnings);
    let new =
        load_config_str(&format!("{base}[model.nerfw]\nappearance_dim = 8\n"), "new.toml", &[]).expect("new name");
    assert!(new.warnings.is_empty());
    assert_eq!(new.config, old.config);
    // A typo under the old name is still caught, under the new name.
    let e = load_config_str(&format!("{base}[model.wild]\nbeta_mn = 0.3\n"), "t.toml", &[]).expect_err("typo");
    assert!(e.to_string().contains("`model.nerfw.beta_mn`") && e.to_string().contains("model.nerfw.beta_min"), "{e}");
}

#[test]
fn the_old_method_kernels_keys_are_read_as_model_kernels_from_the_selected_method() {
    use nerf_core::kernels::Kernels;
    let scene = "[train]\nbatch_size = 64\n[data]\nkind = \"procedural\"\n";
    // A resolved config of an older release holds both method tables: its own method's wins.
    let both = "[model.nerf]\nkernels = \"tensor\"\n[model.ngp]\nkernels = \"fused\"\n";
    for (kind, want) in [("nerf", Kernels::Tensor), ("ngp", Kernels::Fused)] {
        let text = format!("{scene}[model]\nkind = \"{kind}\"\n{both}");
        let old = load_config_str(&text, "old.toml", &[]).expect("old keys load");
        assert_eq!(old.config.model.kernels, want, "model.kind = {kind}");
        assert!(old.warnings.iter().any(|w| w.contains("`model.kernels`")), "{:?}", old.warnings);
        let rewritten = load_config_str(&old.to_toml(), "resolved.toml", &[]).expect("written out");
        assert!(rewritten.warnings.is_empty(), "written under the new name: {:?}", rewritten.warnings);
        assert_eq!(rewritten.config.model.kernels, want);
    }
    let ngp = format!("{scene}[model]\nkind = \"ngp\"\n");
    let set = load_config_str(&ngp, "s.toml", &["model.ngp.kernels=\"tensor\"".into()]).expect("old --set");
    assert_eq!(set.config.model.kernels, Kernels::Tensor);
    let new = load_config_str(&format!("{ngp}kernels = \"tensor\"\n"), "n.toml", &[]).expect("new");
    assert!(new.warnings.is_empty());
    assert_eq!(new.config.model.kernels, Kernels::Tensor);
}

#[test]
fn a_model_that_does_not_suit_the_data_is_refused_naming_where_it_was_set() {
    let e = load_config_str("[model]\nkind = \"nerf\"\n", "p.toml", &[]).expect_err("nerf on an image");
    assert_eq!(e.key(), Some("model.kind"));
    assert!(e.to_string().starts_with("p.toml line 2:") && e.to_string().contains("needs a posed scene"), "{e}");
    let e = load_config_str("[data]\nkind = \"procedural\"\n", "q.toml", &[]).expect_err("an mlp on a scene");
    assert!(e.to_string().starts_with("default:") && e.to_string().contains("is a posed scene"), "{e}");
}
