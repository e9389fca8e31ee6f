//! End-to-end tests of the `nerf-cli` binary: the run directory's contents and the
//! one-line errors for bad input.

mod common;

use std::path::Path;
use std::process::Output;

use common::{assert_one_line_error, cli, configs, ok, read_summary, s};

use nerf_cli::run::image_checkpoint::load_checkpoint_model;
use nerf_cli::run::summary::Summary;

fn scratch(name: &str) -> std::path::PathBuf {
    common::scratch("cli", name)
}

/// `nerf-cli fit ARGS`.
fn run(args: &[&str]) -> Output {
    let mut all = vec!["fit"];
    all.extend_from_slice(args);
    cli(&all)
}

#[test]
fn fit_writes_a_complete_run_directory() {
    let dir = scratch("fit");
    let out_dir = dir.join("run");
    let config = configs().join("image-pe.toml");
    let out = run(&[
        "--config",
        config.to_str().expect("utf8"),
        "--out",
        out_dir.to_str().expect("utf8"),
        "--set",
        "train.steps=40",
        "--set",
        "eval.every=20",
        "--set",
        "train.log_every=10",
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in [
        "config.toml",
        "metrics.jsonl",
        "summary.json",
        "render.png",
        "target.png",
        "checkpoint.bpk",
        "checkpoint.json",
    ] {
        assert!(out_dir.join(f).is_file(), "missing {f}");
    }
    // The resolved config carries the override and no `extends`.
    let resolved = std::fs::read_to_string(out_dir.join("config.toml")).expect("config");
    assert!(resolved.contains("steps = 40") && !resolved.contains("extends"), "{resolved}");
    // metrics.jsonl: steps 1, 10, 20, 30, 40 with the contract's fields; val_psnr at 20 and 40.
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(out_dir.join("metrics.jsonl"))
        .expect("metrics")
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    let steps: Vec<u64> = lines.iter().map(|l| l["step"].as_u64().expect("step")).collect();
    assert_eq!(steps, vec![1, 10, 20, 30, 40]);
    for l in &lines {
        for k in ["elapsed_s", "loss", "psnr"] {
            assert!(l[k].as_f64().is_some_and(f64::is_finite), "{k} in {l}");
        }
    }
    assert!(lines[2]["val_psnr"].is_number() && lines[4]["val_psnr"].is_number());
    assert!(lines[1].get("val_psnr").is_none());
    // summary.json
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).expect("summary")).expect("typed");
    assert_eq!(summary.steps, 40);
    assert_eq!(summary.backend, "flex");
    assert_eq!((summary.width, summary.height), (64, 64));
    assert!(summary.params > 30_000);
    assert_eq!(Some(summary.final_psnr), lines[4]["val_psnr"].as_f64());
    // render.png is the 64x64 reconstruction, and the checkpoint reproduces it.
    let render = nerf_data::ImageData::load(&out_dir.join("render.png")).expect("render");
    let target = nerf_data::ImageData::load(&out_dir.join("target.png")).expect("target");
    assert_eq!((render.width, render.height), (64, 64));
    let psnr = nerf_core::eval::metrics::psnr(&render.pixels, &target.pixels);
    assert!((psnr - summary.final_psnr).abs() < 1e-6, "{psnr} vs {}", summary.final_psnr);
    let device = nerf_cli::backend::device(nerf_core::config::Backend::Flex);
    let (_, model, info) = load_checkpoint_model(&out_dir, &device).expect("checkpoint loads");
    assert_eq!(info.step, 40);
    let again = nerf_core::eval::render_image(&model, 64, 64, &device).round_trip_8bit();
    assert_eq!(again, render, "the checkpoint does not reproduce render.png");
    // A second fit into the same directory refuses and loses nothing.
    let before = std::fs::read(out_dir.join("checkpoint.bpk")).expect("bpk");
    let out = run(&["--config", config.to_str().expect("utf8"), "--out", out_dir.to_str().expect("utf8")]);
    assert_one_line_error(&out, "already holds a run");
    assert_eq!(std::fs::read(out_dir.join("checkpoint.bpk")).expect("bpk"), before);
    // --resume is for scene runs: an image run's checkpoint is refused with one line.
    let out = run(&["--resume", out_dir.to_str().expect("utf8"), "--set", "train.steps=80"]);
    assert_one_line_error(&out, "has no scene checkpoint to resume");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn max_seconds_stops_early_and_still_writes_everything() {
    let dir = scratch("budget");
    let out_dir = dir.join("run");
    let config = configs().join("image-naive.toml");
    let out = run(&[
        "--config",
        config.to_str().expect("utf8"),
        "--out",
        out_dir.to_str().expect("utf8"),
        "--set",
        "train.steps=1000000",
        "--set",
        "train.max_seconds=1.0",
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).expect("summary")).expect("typed");
    assert_eq!(summary.stopped_by, "max_seconds");
    assert!(summary.steps < 1_000_000 && summary.train_seconds >= 1.0);
    assert!(out_dir.join("checkpoint.bpk").is_file());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_gets_one_clear_line() {
    let dir = scratch("bad");
    let cfg = configs().join("image-pe.toml");
    let cfg = cfg.to_str().expect("utf8");
    let out_of = |n: &str| dir.join(n).to_string_lossy().into_owned();

    let missing = dir.join("nope.png");
    let out = run(&["--config", cfg, "--out", &out_of("a"), "--set", &format!("data.path={}", missing.display())]);
    assert_one_line_error(&out, "nope.png");
    assert!(!dir.join("a").exists(), "a failed load must not leave a run directory");

    let empty = dir.join("empty.png");
    std::fs::write(&empty, b"").expect("write");
    let out = run(&["--config", cfg, "--out", &out_of("b"), "--set", &format!("data.path={}", empty.display())]);
    assert_one_line_error(&out, "empty.png");

    let junk = dir.join("junk.jpg");
    std::fs::write(&junk, b"not an image at all").expect("write");
    let out = run(&["--config", cfg, "--out", &out_of("c"), "--set", &format!("data.path={}", junk.display())]);
    assert_one_line_error(&out, "junk.jpg");

    for (set, needle) in [
        ("train.lr=nan", "train.lr"),
        ("train.lr=-0.1", "train.lr"),
        ("train.steps=0", "train.steps"),
        ("train.steps", "expected KEY=VALUE"),
        ("train.stepz=3", "did you mean `train.steps`"),
        ("backend=cuda", "unknown variant `cuda`"),
    ] {
        let out = run(&["--config", cfg, "--out", &out_of("d"), "--set", set]);
        assert_one_line_error(&out, needle);
    }

    let bad_cfg = dir.join("bad.toml");
    std::fs::write(&bad_cfg, "[train]\nsteps = 10\nlearning_rate = 0.1\n").expect("write");
    let out = run(&["--config", bad_cfg.to_str().expect("utf8"), "--out", &out_of("e")]);
    assert_one_line_error(&out, "bad.toml line 3: unknown key `train.learning_rate`");

    let out = run(&["--config", &out_of("missing.toml")]);
    assert_one_line_error(&out, "missing.toml");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn inspect_prints_the_scene_and_draws_its_cameras() {
    let dir = scratch("inspect");
    let cfg = dir.join("procedural.toml");
    std::fs::write(
        &cfg,
        "[data]\nkind = \"procedural\"\nimage_size = 16\nviews = 5\nval_views = 3\n\
         [model]\nkind = \"nerf\"\n[train]\nbatch_size = 64\n",
    )
    .expect("write");
    let png = dir.join("cams.png");
    let out = cli(&["inspect", "--config", cfg.to_str().expect("utf8"), "--out", png.to_str().expect("utf8")]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("train    5 frames  16x16") && stdout.contains("val      3 frames"), "{stdout}");
    assert!(stdout.contains("near 1.000 far 5.000"), "{stdout}");
    let img = nerf_data::ImageData::load(&png).expect("png written");
    assert_eq!((img.width, img.height), (960, 480));
    // Something was drawn in each split's colour: train blue (31, 119, 180).
    let rgb8 = img.to_rgb8();
    assert!(rgb8.chunks(3).any(|p| p == [31, 119, 180]) && rgb8.chunks(3).any(|p| p == [255, 127, 14]));

    let out = cli(&["inspect", "--data", dir.join("no-such-scene").to_str().expect("utf8")]);
    assert_one_line_error(&out, "no-such-scene");
    let out = cli(&["inspect", "--data", dir.to_str().expect("utf8")]);
    assert_one_line_error(&out, "not a scene folder");
    std::fs::remove_dir_all(&dir).ok();
}

/// A tiny COLMAP capture in the text format: 8 cameras of 24×16 on a ring looking at
/// (0.5, 0, 0), and 40 sparse points around it, under `dir/sparse/0` and `dir/images`.
fn tiny_colmap(dir: &Path) {
    use nerf_data::formats::colmap::model::{CameraModel, ColmapCamera, ColmapImage, ColmapModel, ColmapPoint};
    use nerf_data::formats::colmap::{model::matrix_to_quaternion, write_model};
    let mut model = ColmapModel::default();
    let pinhole = CameraModel::from_name("PINHOLE").expect("model");
    model
        .cameras
        .insert(1, ColmapCamera { id: 1, model: pinhole, width: 24, height: 16, params: vec![20.0, 20.0, 12.0, 8.0] });
    std::fs::create_dir_all(dir.join("images")).expect("images");
    let target = [0.5f32, 0.0, 0.0];
    for k in 0..8u32 {
        let a = k as f32 * std::f32::consts::TAU / 8.0;
        let eye = [target[0] + 3.0 * a.cos(), 3.0 * a.sin(), 1.0];
        let c2w = nerf_data::look_at(eye, target, [0.0, 0.0, 1.0]);
        // OpenGL camera-to-world → COLMAP world-to-camera in OpenCV axes.
        let r_cv = [0, 1, 2].map(|i| [c2w[i][0], -c2w[i][1], -c2w[i][2]].map(f64::from));
        let r = [0, 1, 2].map(|i| [0, 1, 2].map(|j| r_cv[j][i]));
        let tvec = [0, 1, 2].map(|i| -(0..3).map(|j| r[i][j] * f64::from(eye[j])).sum::<f64>());
        let name = format!("view_{k}.png");
        let shade = (40 + 25 * k) as u8;
        image::RgbImage::from_pixel(24, 16, image::Rgb([shade, 100, 200 - shade]))
            .save(dir.join("images").join(&name))
            .expect("png");
        model.images.push(ColmapImage {
            id: k + 1,
            qvec: matrix_to_quaternion(r),
            tvec,
            camera_id: 1,
            name,
            points2d: Vec::new(),
        });
    }
    let mut rng = nerf_data::Rng::new(3, 0);
    for id in 1..=40u64 {
        let xyz = [0.5 + rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5];
        model.points.push(ColmapPoint { id, xyz, rgb: [9, 9, 9], error: 1.0, track: Vec::new() });
    }
    write_model(&model, &dir.join("sparse/0"), false).expect("write the model");
}

#[test]
fn a_colmap_capture_is_inspected_with_its_framing_and_fitted_from_the_preset() {
    let dir = scratch("colmap");
    let capture = dir.join("capture");
    tiny_colmap(&capture);
    let png = dir.join("cams.png");
    let out = cli(&["inspect", "--data", s(&capture), "--out", s(&png)]);
    let stdout = ok(&out);
    assert!(stdout.contains(": colmap") && stdout.contains("train    7 frames  24x16"), "{stdout}");
    assert!(stdout.contains("the origin is (0.500, 0.000, 0.000) in the file's frame"), "{stdout}");
    assert!(stdout.contains("40 sparse points, 40 inside the scene box"), "{stdout}");
    let img = nerf_data::ImageData::load(&png).expect("png written").to_rgb8();
    assert!(img.chunks(3).any(|p| p == [170, 120, 70]), "the sparse points are drawn");

    let preset = configs().join("colmap-ngp.toml");
    let out = cli(&["fit", "--config", s(&preset), "--out", s(&dir.join("run0"))]);
    assert_one_line_error(&out, "needs data.path");
    let run = dir.join("run");
    let path = format!("data.path={:?}", s(&capture));
    let sets = [&path, "train.steps=4", "train.max_seconds=0", "train.batch_size=128", "model.ngp.max_log2_table=12"];
    let mut args = vec!["fit", "--config", s(&preset), "--out", s(&run)];
    for set in sets {
        args.extend(["--set", set]);
    }
    ok(&cli(&args));
    let summary = read_summary(&run);
    assert_eq!(summary.steps, 4);

    // NeRF in the Wild on the capture: a latent per training image, the left-half protocol.
    let wild = dir.join("wild");
    let wild_preset = configs().join("lego-wild.toml");
    let mut args = vec!["fit", "--config", s(&wild_preset), "--out", s(&wild)];
    // 8 latent-fitting steps, not the preset's 64: the protocol runs, cheaply (the fit's own
    // validation and the eval each fit a latent per held-out image).
    let wild_sets = ["data.kind=\"colmap\"", "model.nerfw.transient_warmup=0", "eval.appearance_steps=8"];
    for set in sets.iter().copied().chain(wild_sets) {
        args.extend(["--set", set]);
    }
    ok(&cli(&args));
    let report = dir.join("eval.json");
    ok(&cli(&["eval", "--run", s(&wild), "--appearance", "left-half", "--out", s(&report)]));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).expect("eval")).expect("json");
    assert_eq!(json["appearance"], "left-half", "{json}");
    assert!(json["psnr"].as_f64().is_some_and(f64::is_finite), "{json}");
    std::fs::remove_dir_all(&dir).ok();
}
