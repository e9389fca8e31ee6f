//! Bad input, crashes and resumes (docs/reliability.md): each damaged input gets one clear
//! error line and never a panic or an abort; no command writes outside its output folder or
//! loses a checkpoint; what a run reports is true.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::{assert_one_line_error, blender_copy, cli, configs, ok, s};

fn scratch(name: &str) -> PathBuf {
    common::scratch("reliability", name)
}

/// A tiny NeRF on the procedural scene: seconds per run.
const TINY: &str = r#"
backend = "ndarray"
seed = 1
[data]
kind = "procedural"
image_size = 16
views = 6
val_views = 2
[model]
kind = "nerf"
[model.nerf]
position_frequencies = 3
direction_frequencies = 1
width = 16
depth = 2
skips = []
color_width = 8
coarse_samples = 8
fine_samples = 0
[train]
steps = 20
lr = 1e-2
batch_size = 64
log_every = 1
checkpoint_every = 10
[eval]
every = 0
val_images = 1
chunk = 256
"#;

fn tiny(dir: &Path) -> PathBuf {
    let p = dir.join("tiny.toml");
    std::fs::write(&p, TINY).expect("config");
    p
}

/// `nerf-cli fit --config CFG --out OUT --quiet --set ...`.
fn fit(cfg: &Path, out: &Path, sets: &[&str]) -> Output {
    let mut args = vec!["fit", "--config", s(cfg), "--out", s(out), "--quiet"];
    for set in sets {
        args.extend(["--set", set]);
    }
    cli(&args)
}

fn metrics_steps(run: &Path) -> Vec<u64> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .expect("metrics")
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("json")["step"].as_u64().expect("step"))
        .collect()
}

fn metrics_lr(run: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .expect("metrics")
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("json");
            (v["step"].as_u64().expect("step"), v["lr"].as_f64().expect("lr"))
        })
        .collect()
}

#[test]
fn a_downscale_that_leaves_no_pixels_is_refused_before_a_run_directory_exists() {
    let dir = scratch("downscale");
    blender_copy(&dir.join("scene"), false);
    let cfg = tiny(&dir);
    let run = dir.join("run");
    let scene = format!("data.path={:?}", s(&dir.join("scene")));
    let out = fit(&cfg, &run, &["data.kind=\"blender\"", &scene, "data.downscale=1000"]);
    assert_one_line_error(&out, "data.downscale = 1000 leaves no pixels");
    assert!(!run.exists(), "a half-made run directory was left");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sizes_past_the_machine_are_refused_naming_the_key() {
    let dir = scratch("sizes");
    let cfg = tiny(&dir);
    for (set, key) in [
        ("train.batch_size=1000000000000", "train.batch_size"),
        ("model.nerf.width=100000", "model.nerf.width"),
        ("model.nerf.coarse_samples=10000000", "model.nerf.coarse_samples"),
        ("data.image_size=100000", "data.image_size"),
    ] {
        let run = dir.join("run");
        // The limit is given, so that the test does not depend on this machine's memory.
        let out =
            cli(&["fit", "--config", s(&cfg), "--out", s(&run), "--quiet", "--max-memory", "16GiB", "--set", set]);
        assert_one_line_error(&out, key);
        assert!(String::from_utf8_lossy(&out.stderr).contains("needs about"), "{set}");
        assert!(!run.exists(), "{set}: a run directory was left");
    }
    // --max-memory sets the limit: the tiny run fits in 1 GiB and not in 1 KiB.
    let run = dir.join("small");
    assert_one_line_error(
        &cli(&["fit", "--config", s(&cfg), "--out", s(&run), "--max-memory", "1KiB"]),
        "--max-memory",
    );
    ok(&cli(&["fit", "--config", s(&cfg), "--out", s(&run), "--quiet", "--max-memory", "1GiB"]));
    let mpi = ["--set", "model.kind=\"mpi\"", "--set", "model.mpi.planes=1000000", "--max-memory", "16GiB"];
    let mpi_run = dir.join("mpi");
    let mut args = vec!["fit", "--config", s(&cfg), "--out", s(&mpi_run), "--quiet"];
    args.extend(mpi);
    assert_one_line_error(&cli(&args), "model.mpi.planes");
    let ngp = ["model.kind=\"ngp\"", "model.ngp.base_resolution=4194303", "model.ngp.finest_resolution=4194303"];
    assert_one_line_error(&fit(&cfg, &dir.join("ngp"), &ngp), "model.ngp.base_resolution");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_wild_command_writes_only_inside_its_output_folder() {
    let dir = scratch("wildpath");
    let scene = dir.join("scene");
    blender_copy(&scene, false);
    let victim = scene.join("train/r_0.png");
    let original = std::fs::read(&victim).expect("source image");
    for bad in [s(&scene.join("train/r_0")).to_string(), "../scene/train/r_0".to_owned()] {
        let json_path = scene.join("transforms_train.json");
        let mut json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json_path).expect("json")).expect("parse");
        json["frames"][0]["file_path"] = serde_json::json!(bad);
        std::fs::write(&json_path, json.to_string()).expect("write");
        let out = dir.join("out");
        let _ = std::fs::remove_dir_all(&out);
        let o = cli(&["wild", "--data", s(&scene), "--out", s(&out)]);
        assert_one_line_error(&o, "leaves the scene folder");
        assert_eq!(std::fs::read(&victim).expect("source image"), original, "{bad}: the source image was overwritten");
        assert!(!out.exists(), "{bad}: a half-made copy was left behind");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_resume_cannot_change_the_model_even_with_force_and_keeps_its_checkpoint() {
    let dir = scratch("shape");
    let cfg = tiny(&dir);
    let run = dir.join("run");
    ok(&fit(&cfg, &run, &[]));
    let files = || {
        let mut v: Vec<String> = std::fs::read_dir(&run)
            .expect("ls")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let before = files();
    for set in ["model.nerf.width=64", "model.kind=\"ngp\"", "model.nerf.coarse_samples=16"] {
        let out = cli(&["fit", "--resume", s(&run), "--set", "train.steps=30", "--set", set, "--force", "--quiet"]);
        assert_one_line_error(&out, "changes the model the checkpoint holds");
        assert_eq!(files(), before, "{set}: the run directory changed");
    }
    // Keys that do not change the model still resume with --force.
    ok(&cli(&["fit", "--resume", s(&run), "--set", "train.steps=30", "--set", "train.lr=5e-3", "--force", "--quiet"]));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_failed_checkpoint_write_stops_the_run_at_once_with_the_last_good_checkpoint_intact() {
    let dir = scratch("fullwrite");
    let cfg = tiny(&dir);
    let run = dir.join("run");
    // A directory where the step-10 weights would go: the write fails as on a full disk.
    std::fs::create_dir_all(run.join("optimizer-0000010.bpk")).expect("blocker");
    let out = fit(&cfg, &run, &["train.checkpoint_every=5", "train.steps=40"]);
    assert_one_line_error(&out, "checkpoint at step 10");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("keeps its last good checkpoint (step 5)"), "{err}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("info")).expect("json");
    assert_eq!(info["step"], 5);
    assert_eq!(metrics_steps(&run).last(), Some(&10), "training went on after the failed write");
    assert!(!run.join("model-0000010.bpk").exists(), "the failed checkpoint's files were left");
    assert!(run.join("model-0000005.bpk").exists());
    // The good checkpoint resumes.
    std::fs::remove_dir_all(run.join("optimizer-0000010.bpk")).expect("unblock");
    ok(&cli(&["fit", "--resume", s(&run), "--quiet"]));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn reports_say_what_is_true() {
    let dir = scratch("reports");
    let cfg = tiny(&dir);
    // A divergence before any checkpoint does not claim one.
    let run = dir.join("diverged");
    let out = fit(&cfg, &run, &["train.lr=1e30", "train.checkpoint_every=0"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("has no checkpoint") && !err.contains("keeps"), "{err}");
    // eval --data on a procedural run is refused; render --frames 0 too.
    let run = dir.join("run");
    ok(&fit(&cfg, &run, &[]));
    assert_one_line_error(&cli(&["eval", "--run", s(&run), "--data", s(&dir)]), "procedural scene");
    let o = cli(&["render", "--run", s(&run), "--frames", "0"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--frames"), "render --frames 0");
    // eval without a checkpoint leaves nothing behind.
    std::fs::remove_file(run.join("checkpoint.json")).expect("rm");
    let o = cli(&["eval", "--run", s(&run)]);
    assert!(!o.status.success() && !run.join("eval-val").exists(), "eval left an empty eval-val/");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_flipped_bit_in_a_checkpoint_file_is_caught() {
    let dir = scratch("bitflip");
    let cfg = tiny(&dir);
    let run = dir.join("run");
    ok(&fit(&cfg, &run, &[]));
    ok(&cli(&["eval", "--run", s(&run)]));
    let weights = run.join("model-0000020.bpk");
    let mut bytes = std::fs::read(&weights).expect("weights");
    let at = bytes.len() - 7;
    bytes[at] ^= 0x10;
    std::fs::write(&weights, &bytes).expect("write");
    for args in [vec!["eval", "--run", s(&run)], vec!["fit", "--resume", s(&run), "--set", "train.steps=30", "--quiet"]]
    {
        assert_one_line_error(&cli(&args), "model-0000020.bpk does not match the checksum");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_resume_after_a_crash_keeps_one_metrics_line_per_step_and_removes_stale_temporaries() {
    let dir = scratch("crash");
    let cfg = tiny(&dir);
    let run = dir.join("run");
    ok(&fit(&cfg, &run, &[]));
    // A crash after step 25 with the checkpoint at 20: steps 21..=25 were logged, and a write
    // of a killed process (no such pid) left its temporary file.
    let mut text = std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics");
    for step in 21..=25 {
        text.push_str(&format!(
            "{{\"step\": {step}, \"elapsed_s\": 1.0, \"loss\": 0.1, \"psnr\": 10.0, \"lr\": 0.01}}\n"
        ));
    }
    std::fs::write(run.join("metrics.jsonl"), text).expect("write");
    let stale = run.join(".model-0000030.bpk.tmp-4194304");
    std::fs::write(&stale, b"half").expect("stale");
    ok(&cli(&["fit", "--resume", s(&run), "--set", "train.steps=40", "--quiet"]));
    let steps = metrics_steps(&run);
    assert_eq!(steps, (1..=40).collect::<Vec<_>>(), "one line per step, in order");
    assert!(!stale.exists(), "the stale temporary file is still there");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_default_schedule_resumes_on_the_horizon_it_started_with() {
    let dir = scratch("schedule");
    let cfg = tiny(&dir);
    // 20 steps under the default lr_decay_steps = 0 decay over 19 steps; resumed to 40 steps
    // they keep that horizon, which is a 40-step run with lr_decay_steps = 19, bit for bit.
    let (split, straight) = (dir.join("split"), dir.join("straight"));
    ok(&fit(&cfg, &split, &["train.steps=20", "train.lr_final_ratio=0.1"]));
    ok(&cli(&["fit", "--resume", s(&split), "--set", "train.steps=40", "--quiet"]));
    ok(&fit(&cfg, &straight, &["train.steps=40", "train.lr_final_ratio=0.1", "train.lr_decay_steps=19"]));
    let (a, b) = (metrics_lr(&split), metrics_lr(&straight));
    assert_eq!(a.len(), 40);
    assert_eq!(a, b, "the resumed schedule");
    // No jump at the resume: the rate keeps falling by the same factor per step.
    let ratio = |i: usize| a[i + 1].1 / a[i].1;
    assert!((ratio(19) - ratio(18)).abs() < 1e-12, "{} vs {}", ratio(19), ratio(18));
    let loss = |run: &Path| std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics");
    assert_eq!(
        loss(&split)
            .lines()
            .last()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("json")["loss"].clone()),
        loss(&straight)
            .lines()
            .last()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("json")["loss"].clone()),
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_schedule_by_the_clock_follows_the_training_seconds_across_a_resume() {
    let dir = scratch("clock");
    let cfg = tiny(&dir);
    let run = dir.join("run");
    // A decay by a factor 10 every 50 ms of training: the rate of each step is the rate at the
    // training seconds before it, which the previous step's metrics line reports; a resume
    // continues from the seconds its checkpoint recorded, not from 0.
    let sets = ["train.lr_final_ratio=0.1", "train.lr_decay_seconds=0.05"];
    ok(&fit(&cfg, &run, &sets));
    let checkpoint: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("checkpoint")).expect("json");
    let recorded = checkpoint["train_seconds"].as_f64().expect("train_seconds in checkpoint.json");
    ok(&cli(&["fit", "--resume", s(&run), "--set", "train.steps=40", "--quiet"]));
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(run.join("metrics.jsonl"))
        .expect("metrics")
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    assert_eq!(lines.len(), 40);
    let elapsed = |i: usize| lines[i]["elapsed_s"].as_f64().expect("elapsed_s");
    assert_eq!(elapsed(19), recorded, "the checkpoint records the seconds trained");
    for (i, line) in lines.iter().enumerate() {
        let before = match i {
            0 => 0.0,
            20 => recorded,
            i if i > 20 => recorded + elapsed(i - 1),
            i => elapsed(i - 1),
        };
        let want = 1e-2 * 0.1f64.powf(before / 0.05);
        let lr = line["lr"].as_f64().expect("lr");
        assert!((lr - want).abs() <= 1e-12 * want, "step {}: lr {lr}, want {want}", i + 1);
    }
    assert!(lines[39]["lr"].as_f64().expect("lr") < 1e-2, "the rate fell");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_damaged_clock_in_a_checkpoint_or_a_clock_schedule_for_stereo_is_refused_naming_it() {
    let dir = scratch("clock-bad");
    let cfg = tiny(&dir);
    let run = dir.join("run");
    ok(&fit(&cfg, &run, &["train.steps=10"]));
    let path = run.join("checkpoint.json");
    let text = std::fs::read_to_string(&path).expect("checkpoint");
    let mut info: serde_json::Value = serde_json::from_str(&text).expect("json");
    info["train_seconds"] = serde_json::json!(-1.0);
    std::fs::write(&path, info.to_string()).expect("write");
    let out = cli(&["fit", "--resume", s(&run), "--set", "train.steps=20", "--quiet"]);
    assert_one_line_error(&out, "train_seconds -1 is invalid");
    assert_eq!(metrics_steps(&run).len(), 10, "the refused resume wrote nothing");
    // `stereo` decays by steps: the clock schedule is refused before any data is read.
    let out = cli(&[
        "stereo",
        "--config",
        s(&cfg),
        "--out",
        s(&dir.join("stereo")),
        "--set",
        "model.kind=\"mpi\"",
        "--set",
        "train.lr_decay_seconds=60",
    ]);
    assert_one_line_error(&out, "stereo decays by steps");
    assert!(String::from_utf8_lossy(&out.stderr).contains("lr_decay_seconds"));
    assert!(!dir.join("stereo").exists(), "no output folder for a refused run");
    std::fs::remove_dir_all(&dir).ok();
}

/// Writes the procedural Blender copy with frame 0's transform replaced by `matrix`.
fn blender_with_transform(dir: &Path, matrix: serde_json::Value) -> PathBuf {
    let scene = dir.join("scene");
    let _ = std::fs::remove_dir_all(&scene);
    blender_copy(&scene, false);
    let json_path = scene.join("transforms_train.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).expect("json")).expect("parse");
    json["frames"][0]["transform_matrix"] = matrix;
    std::fs::write(&json_path, json.to_string()).expect("write");
    scene
}

#[test]
fn cameras_that_cannot_make_rays_are_refused_naming_the_frame() {
    let dir = scratch("cameras");
    let cfg = tiny(&dir);
    let scaled =
        serde_json::json!([[3.0, 0.0, 0.0, 0.0], [0.0, 3.0, 0.0, 0.0], [0.0, 0.0, 3.0, 4.0], [0.0, 0.0, 0.0, 1.0]]);
    let zero =
        serde_json::json!([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 4.0], [0.0, 0.0, 0.0, 1.0]]);
    let skewed =
        serde_json::json!([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 4.0], [5.0, 6.0, 7.0, 8.0]]);
    for (matrix, needle) in [(scaled, "not orthonormal"), (zero, "not orthonormal"), (skewed, "not a rigid pose")] {
        let scene = blender_with_transform(&dir, matrix);
        let data = format!("data.path={:?}", s(&scene));
        let out = fit(&cfg, &dir.join("run"), &["data.kind=\"blender\"", &data]);
        assert_one_line_error(&out, needle);
        assert!(String::from_utf8_lossy(&out.stderr).contains("r_0"), "the frame is named");
        let inspect = cli(&["inspect", "--data", s(&scene)]);
        assert_one_line_error(&inspect, needle);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn steps_whose_rays_take_no_sample_stop_the_fit_naming_what_to_check() {
    // An ngp marching step far longer than the scene box: no ray takes a sample, so the loss
    // does not depend on any parameter (it used to panic in the backward pass).
    let dir = scratch("nosamples");
    let cfg = tiny(&dir);
    let run = dir.join("run");
    let out = fit(&cfg, &run, &["model.kind=\"ngp\"", "model.ngp.max_log2_table=12", "model.ngp.step=1e30"]);
    assert_one_line_error(&out, "took no samples along their rays");
    assert!(String::from_utf8_lossy(&out.stderr).contains("model.ngp.step"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_gl_only_wgpu_adapter_is_refused_with_a_clear_message() {
    // Hiding every Vulkan driver leaves wgpu Mesa's GL backend, which cannot run the kernels
    // (no subgroups for matmul): the fit must say so at once, not run for minutes.
    let dir = scratch("gl");
    let cfg = tiny(&dir);
    let run = dir.join("run");
    let started = std::time::Instant::now();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_nerf-cli"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("VK_ICD_FILENAMES", "/nonexistent.json")
        .env("VK_DRIVER_FILES", "/nonexistent.json")
        .args(["fit", "--config", s(&cfg), "--out", s(&run), "--quiet", "--set", "backend=\"wgpu\""])
        .output()
        .expect("runs");
    assert_one_line_error(&out, "backend \"wgpu\"");
    assert!(started.elapsed().as_secs() < 120, "the refusal took {:?}", started.elapsed());
    assert!(!run.exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn presets_still_fit_under_the_memory_guard() {
    // The estimate is meant to refuse absurd sizes only: every preset's estimate is far below
    // a laptop's memory.
    for preset in ["quickstart.toml", "quickstart-ngp.toml", "image-pe.toml", "image-gaussian.toml"] {
        let dir = scratch(&format!("preset-{preset}"));
        let out = dir.join("run");
        let path = configs().join(preset);
        let o = cli(&[
            "fit",
            "--config",
            s(&path),
            "--out",
            s(&out),
            "--quiet",
            "--set",
            "train.steps=1",
            "--max-memory",
            "4GiB",
        ]);
        ok(&o);
        std::fs::remove_dir_all(&dir).ok();
    }
}
