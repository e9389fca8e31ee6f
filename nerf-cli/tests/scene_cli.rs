//! End-to-end NeRF runs through the binary: fit on a small scene, resume equality, the
//! divergence guard, eval and render outputs.

mod common;

use std::path::{Path, PathBuf};

use common::{blender_copy, cli, ok, read_summary};

use nerf_cli::run::scene_checkpoint::SceneCheckpointInfo;
use nerf_data::{ProceduralScene, Split};

fn scratch(name: &str) -> PathBuf {
    common::scratch("scene", name)
}

/// A tiny NeRF recipe on the procedural scene (24×24 views), seconds per run.
const TINY: &str = r#"
backend = "flex"
seed = 3
[data]
kind = "procedural"
image_size = 24
views = 12
val_views = 2
[model]
kind = "nerf"
[model.nerf]
position_frequencies = 4
direction_frequencies = 2
width = 48
depth = 2
skips = []
color_width = 16
density_activation = "softplus"
coarse_samples = 24
fine_samples = 0
[train]
steps = 300
lr = 1e-2
lr_final_ratio = 0.1
batch_size = 256
log_every = 20
checkpoint_every = 50
[eval]
every = 150
val_images = 0
chunk = 512
"#;

fn write_config(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, format!("{TINY}\n{extra}")).expect("config");
    p
}

/// Measured on this machine (flex, 300 steps, seed 3, ~5 s): val PSNR 21.3 dB; an untrained
/// model scores ~10 dB (the white floor of this scene). The bar sits between.
const TINY_VAL_PSNR_BAR: f64 = 18.0;

#[test]
fn a_short_fit_on_the_procedural_scene_learns_it() {
    let dir = scratch("fit");
    let cfg = write_config(&dir, "tiny.toml", "");
    let run = dir.join("run");
    ok(&cli(&["fit", "--config", cfg.to_str().expect("utf8"), "--out", run.to_str().expect("utf8"), "--quiet"]));
    let s = read_summary(&run);
    eprintln!("tiny procedural fit: val PSNR {:.2} dB in {:.1} s", s.final_psnr, s.train_seconds);
    assert_eq!(s.steps, 300);
    assert!(s.final_psnr > TINY_VAL_PSNR_BAR, "val PSNR {:.2} dB", s.final_psnr);
    // 300 steps of 256 rays over the training time, and the model's own parameter count.
    let rays = s.rays_per_s.expect("rays/s") * s.train_seconds;
    assert!((rays - 300.0 * 256.0).abs() < 1e-6 * rays, "{rays} rays");
    let config = nerf_core::config::load_config(&cfg, &[]).expect("config").config;
    let model = nerf_core::models::nerf::NerfModelConfig::from_run(&config).init(&burn::prelude::Device::flex());
    assert_eq!(s.params, burn::module::Module::num_params(&model));
    let info: SceneCheckpointInfo =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("info")).expect("typed");
    assert_eq!(info.step, 300);
    assert!(run.join(&info.weights).is_file() && run.join(&info.optimizer).is_file());
    // Only the latest step's files are kept.
    let bpk = std::fs::read_dir(&run)
        .expect("ls")
        .filter(|e| e.as_ref().is_ok_and(|e| e.file_name().to_string_lossy().ends_with(".bpk")))
        .count();
    assert_eq!(bpk, 2);
    let lines = std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics");
    let val: Vec<f64> =
        lines.lines().filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?["val_psnr"].as_f64()).collect();
    assert_eq!(val.len(), 2, "validation at steps 150 and 300");

    // eval: per-image scores, the mean, images on disk.
    let json = ok(&cli(&["eval", "--run", run.to_str().expect("utf8"), "--split", "val"]));
    let report: serde_json::Value = serde_json::from_str(&json).expect("eval json");
    let images = report["images"].as_array().expect("images");
    assert_eq!(images.len(), 2);
    let mean = images.iter().map(|i| i["psnr"].as_f64().expect("psnr")).sum::<f64>() / 2.0;
    assert!((report["psnr"].as_f64().expect("psnr") - mean).abs() < 1e-9);
    assert!(
        (report["psnr"].as_f64().expect("psnr") - s.final_psnr).abs() < 1e-6,
        "eval agrees with the fit's final validation"
    );
    let saved = nerf_data::ImageData::load(&run.join("eval-val/val_000.png")).expect("render saved");
    assert_eq!((saved.width, saved.height), (24, 24));
    // The saved render scores what the JSON says against the composited target.
    let target = ProceduralScene::default().split(Split::Val, 2, 24, [1.0; 3]).frames[0]
        .image
        .composite([1.0; 3])
        .round_trip_8bit();
    let p = nerf_core::eval::metrics::psnr(&saved.pixels, &target.pixels);
    assert!((p - images[0]["psnr"].as_f64().expect("psnr")).abs() < 1e-6);
    // --targets writes that target beside the renders, and scores the same.
    assert!(!run.join("eval-val/targets").exists(), "targets only when asked");
    let again = ok(&cli(&["eval", "--run", run.to_str().expect("utf8"), "--split", "val", "--targets"]));
    let again: serde_json::Value = serde_json::from_str(&again).expect("eval json");
    assert_eq!(again["psnr"], report["psnr"]);
    let written = nerf_data::ImageData::load(&run.join("eval-val/targets/val_000.png")).expect("target saved");
    assert_eq!(written.pixels, target.pixels, "the target as scored");
    assert!(run.join("eval-val/targets/val_001.png").exists());

    // render: an orbit of 4 cameras.
    let out = dir.join("orbit");
    ok(&cli(&[
        "render",
        "--run",
        run.to_str().expect("utf8"),
        "--path",
        "orbit",
        "--frames",
        "4",
        "--out",
        out.to_str().expect("utf8"),
    ]));
    for i in 0..4 {
        for kind in ["rgb", "depth", "opacity"] {
            let img = nerf_data::ImageData::load(&out.join(format!("{kind}_{i:03}.png"))).expect("frame");
            assert_eq!((img.width, img.height), (24, 24));
        }
    }
    // The orbit looks at the spheres: the centre pixel is opaque in every frame.
    for i in 0..4 {
        let o = nerf_data::ImageData::load(&out.join(format!("opacity_{i:03}.png"))).expect("opacity");
        let c = o.pixels[(12 * 24 + 12) * 3];
        assert!(c > 0.5, "frame {i} centre opacity {c}");
    }
    let gif = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(out.join("video.gif")).expect("gif"),
    ))
    .expect("decodes");
    use image::AnimationDecoder;
    assert_eq!(gif.into_frames().count(), 4);
    let bad = cli(&["render", "--run", run.to_str().expect("utf8"), "--path", "bogus"]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("unknown --path bogus"));
    std::fs::remove_dir_all(&dir).ok();
}

/// Every parameter value of a run's checkpoint.
fn checkpoint_values(run: &Path) -> Vec<Vec<f32>> {
    let config = nerf_core::config::load_config(&run.join("config.toml"), &[]).expect("config").config;
    let device = nerf_cli::backend::device(config.backend);
    let (model, _) = nerf_cli::run::scene_checkpoint::load_scene_model(run, &device).expect("checkpoint");
    struct V(Vec<Vec<f32>>);
    impl burn::module::ModuleVisitor for V {
        fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<burn::prelude::Tensor<D>>) {
            self.0.push(p.val().into_data().convert::<f32>().iter::<f32>().collect());
        }
    }
    let mut v = V(Vec::new());
    burn::module::Module::visit(&model, &mut v);
    v.0
}

/// `checkpoint.json` of a run.
fn read_info(run: &Path) -> SceneCheckpointInfo {
    serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("info")).expect("typed")
}

/// Fits `cfg` for 40 steps straight (`dir/straight`) and for 20 (`dir/split`, to be resumed),
/// with `sets` applied to both.
fn fit_straight_and_split(dir: &Path, cfg: &Path, sets: &[&str]) -> (PathBuf, PathBuf) {
    let (straight, split) = (dir.join("straight"), dir.join("split"));
    for (run, steps) in [(&straight, "train.steps=40"), (&split, "train.steps=20")] {
        let mut args =
            vec!["fit", "--config", cfg.to_str().expect("utf8"), "--out", run.to_str().expect("utf8"), "--set", steps];
        args.extend_from_slice(sets);
        ok(&cli(&args));
    }
    (straight, split)
}

/// The settings of the exact-resume tests: ndarray (bit-exact), no validation, a checkpoint
/// every 10 steps and a schedule fixed at 40 steps.
const EXACT_RESUME: [&str; 11] = [
    "--set",
    "backend=\"ndarray\"",
    "--set",
    "eval.every=0",
    "--set",
    "eval.val_images=0",
    "--set",
    "train.checkpoint_every=10",
    "--set",
    "train.lr_decay_steps=40",
    "--quiet",
];

/// [`fit_straight_and_split`] with [`EXACT_RESUME`] and `extra`, then the split run resumed
/// to 40 steps: the two runs should then hold the same checkpoint.
fn fit_straight_and_resumed(dir: &Path, cfg: &Path, extra: &[&str]) -> (PathBuf, PathBuf) {
    let (straight, split) = fit_straight_and_split(dir, cfg, &[&EXACT_RESUME[..], extra].concat());
    ok(&cli(&["fit", "--resume", split.to_str().expect("utf8"), "--set", "train.steps=40", "--quiet"]));
    (straight, split)
}

#[test]
fn n_steps_then_resume_equals_2n_steps_on_ndarray() {
    let dir = scratch("resume");
    let cfg = write_config(&dir, "r.toml", "");
    let sets = ["--set", "backend=\"ndarray\"", "--set", "train.lr_decay_steps=40", "--set", "eval.every=0", "--quiet"];
    let (straight, split) = fit_straight_and_split(&dir, &cfg, &sets);
    // A resume that changes another key is refused with the differences listed.
    let out = cli(&[
        "fit",
        "--resume",
        split.to_str().expect("utf8"),
        "--set",
        "train.steps=40",
        "--set",
        "train.lr=0.5",
        "--quiet",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("train.lr: 0.01 -> 0.5") && err.contains("--force"), "{err}");
    ok(&cli(&["fit", "--resume", split.to_str().expect("utf8"), "--set", "train.steps=40", "--quiet"]));
    let (ia, ib) = (read_info(&straight), read_info(&split));
    assert_eq!((ia.step, ib.step), (40, 40));
    assert_eq!(ia.rng_state, ib.rng_state, "the random stream continued");
    // Parameter values (the files also hold per-run parameter ids, so bytes differ).
    let (va, vb) = (checkpoint_values(&straight), checkpoint_values(&split));
    assert_eq!(va.len(), vb.len());
    let max_diff =
        va.iter().zip(&vb).flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs())).fold(0.0f32, f32::max);
    assert!(max_diff == 0.0, "20 + resume + 20 steps differ from 40 steps by up to {max_diff}");
    // metrics.jsonl of the resumed run continues after step 20.
    let steps: Vec<u64> = std::fs::read_to_string(split.join("metrics.jsonl"))
        .expect("metrics")
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("json")["step"].as_u64().expect("step"))
        .collect();
    assert_eq!(steps.last(), Some(&40));
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "{steps:?}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The NGP preset on the procedural scene, shortened.
fn ngp_config(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(common::configs().join("quickstart-ngp.toml")).expect("preset");
    let p = dir.join("ngp.toml");
    // The preset at a quarter of its pixels and samples per step: these tests check that runs
    // resume, evaluate and render exactly, not how well they learn.
    let text = text
        .replace("image_size = 32", "image_size = 16")
        .replace("sample_budget = 16384", "sample_budget = 4096")
        .replace("batch_size = 2048", "batch_size = 512");
    std::fs::write(&p, text).expect("config");
    p
}

/// Rewrites `run`'s checkpoint.json as format 1 wrote it (the model under an `ngp` key, NeRF-W's
/// shape as `wild` where `nerfw`, the grid's file and counters at the top level) and returns the
/// format-2 original, to restore.
fn write_format_one(run: &Path, nerfw: bool) -> serde_json::Value {
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("info")).expect("json");
    let mut old = info.clone();
    let obj = old.as_object_mut().expect("object");
    for key in ["format", "model", "state_values", "state_files"] {
        obj.remove(key);
    }
    let mut ngp = info["model"].clone();
    ngp.as_object_mut().expect("shape").remove("kind");
    if nerfw {
        let field = ngp["field"].as_object_mut().expect("field");
        let shape = field.remove("nerfw").expect("the NeRF-W shape");
        field.insert("wild".into(), shape); // its name in format 1
    }
    obj.insert("ngp".into(), ngp);
    obj.insert("occupancy".into(), info["state_files"]["occupancy"].clone());
    // Format 1 stored the update count as an integer.
    let updates = info["state_values"]["occupancy_updates"].as_f64().expect("updates") as u64;
    obj.insert("occupancy_updates".into(), serde_json::json!(updates));
    obj.insert("culled".into(), info["state_values"]["culled"].clone());
    std::fs::write(run.join("checkpoint.json"), serde_json::to_string_pretty(&old).expect("text")).expect("write");
    info
}

#[test]
fn ngp_fits_evaluates_renders_and_resumes_exactly_on_ndarray() {
    let dir = scratch("ngp");
    let cfg = ngp_config(&dir);
    let (straight, split) = fit_straight_and_resumed(&dir, &cfg, &[]);
    let (ia, ib) = (read_info(&straight), read_info(&split));
    assert_eq!((ia.step, ib.step), (40, 40));
    assert_eq!(ia.rng_state, ib.rng_state, "the random stream continued");
    let shape = |i: &SceneCheckpointInfo| serde_json::to_value(&i.model).expect("json");
    assert_eq!(shape(&ia), shape(&ib), "the resolved model shape is stored");
    assert_eq!(shape(&ia)["kind"], "ngp");
    assert_eq!(ia.state_values.get("occupancy_updates"), Some(&5.0), "{:?}", ia.state_values);
    let grid_file = |i: &SceneCheckpointInfo| i.state_files.get("occupancy").expect("grid file").clone();
    let read = |run: &Path, name: String| std::fs::read(run.join(name)).expect("grid");
    assert!(read(&straight, grid_file(&ia)) == read(&split, grid_file(&ib)), "the occupancy grid resumed exactly");
    // Only the latest grid is kept.
    let grids = std::fs::read_dir(&split)
        .expect("ls")
        .filter(|e| e.as_ref().is_ok_and(|e| e.file_name().to_string_lossy().starts_with("occupancy-")))
        .count();
    assert_eq!(grids, 1);
    assert!(checkpoint_values(&straight) == checkpoint_values(&split), "20 + resume + 20 steps equal 40 steps");
    // eval and render read the model (and its grid) back without the scene's sizing.
    let json = ok(&cli(&["eval", "--run", straight.to_str().expect("utf8"), "--split", "val"]));
    let report: serde_json::Value = serde_json::from_str(&json).expect("eval json");
    let psnr = report["psnr"].as_f64().expect("psnr");
    assert!((psnr - read_summary(&straight).final_psnr).abs() < 1e-6, "eval agrees with the fit");
    // A checkpoint.json of format 1 (the model named by an `ngp` key, the grid by
    // `occupancy`) still loads, to the same scores.
    let info = write_format_one(&straight, false);
    let again: serde_json::Value =
        serde_json::from_str(&ok(&cli(&["eval", "--run", straight.to_str().expect("utf8"), "--split", "val"])))
            .expect("json");
    assert_eq!(again["psnr"].as_f64(), Some(psnr), "a format-1 checkpoint evaluates the same");
    std::fs::write(straight.join("checkpoint.json"), serde_json::to_string_pretty(&info).expect("text"))
        .expect("restore");
    let out = dir.join("orbit");
    ok(&cli(&[
        "render",
        "--run",
        straight.to_str().expect("utf8"),
        "--path",
        "orbit",
        "--frames",
        "2",
        "--out",
        out.to_str().expect("utf8"),
    ]));
    let img = nerf_data::ImageData::load(&out.join("rgb_001.png")).expect("frame");
    assert_eq!((img.width, img.height), (16, 16));
    // A truncated occupancy grid is refused, naming the file: its checksum no longer matches.
    let grid = grid_file(&ia);
    std::fs::write(straight.join(&grid), [0u8; 12]).expect("truncate");
    let bad = cli(&["eval", "--run", straight.to_str().expect("utf8"), "--split", "val"]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains(&grid) && err.contains("the file is damaged"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_divergence_guard_stops_and_keeps_the_last_good_checkpoint() {
    let dir = scratch("diverge");
    let cfg = write_config(&dir, "d.toml", "");
    let run = dir.join("run");
    let out = cli(&[
        "fit",
        "--config",
        cfg.to_str().expect("utf8"),
        "--out",
        run.to_str().expect("utf8"),
        "--quiet",
        "--set",
        "train.lr=1e10",
        "--set",
        "train.checkpoint_every=1",
        "--set",
        "train.steps=100",
        "--set",
        "eval.every=0",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // lr = 1e3 does not diverge here: Adam's steps are ~lr in size, the sigmoid and softplus
    // heads saturate and the renderer clamps optical depth, so the loss stays finite (the
    // network just dies). At 1e10 the weights overflow f32 in the first update.
    assert!(!out.status.success(), "lr = 1e10 should diverge: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].contains("training diverged at step")
            && lines[0].contains("not finite")
            && lines[0].contains("learning rate too high"),
        "{stderr}"
    );
    assert!(lines[0].contains("keeps its last good checkpoint"), "{stderr}");
    let step: usize = lines[0]
        .split("at step ")
        .nth(1)
        .and_then(|s| s.split(':').next())
        .and_then(|s| s.trim().parse().ok())
        .expect("step in message");
    let info: SceneCheckpointInfo =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("info")).expect("typed");
    assert_eq!(info.step, step - 1, "the checkpoint is the last good step");
    // The run says in a file that the guard stopped it (sweeps tell a divergence from a crash).
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("divergence.json")).expect("divergence.json"))
            .expect("json");
    assert_eq!(record["step"].as_u64(), Some(step as u64), "{record}");
    assert!(record["reason"].as_str().is_some_and(|r| r.contains("not finite")), "{record}");
    let config = nerf_core::config::load_config(&run.join("config.toml"), &[]).expect("config").config;
    let device = nerf_cli::backend::device(config.backend);
    nerf_cli::run::scene_checkpoint::load_scene_model(&run, &device).expect("the last good checkpoint loads");

    // Rollback: three rollbacks with halved learning rates, then the same error.
    let run2 = dir.join("rollback");
    let out = cli(&[
        "fit",
        "--config",
        cfg.to_str().expect("utf8"),
        "--out",
        run2.to_str().expect("utf8"),
        "--quiet",
        "--set",
        "train.lr=1e10",
        "--set",
        "train.divergence=\"rollback\"",
        "--set",
        "train.steps=100",
        "--set",
        "eval.every=0",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert_eq!(stderr.matches("rolled back to step").count(), 3, "{stderr}");
    assert!(stderr.contains("scaled by 0.125"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_on_an_all_white_copy_scores_the_white_floor() {
    let dir = scratch("white");
    let scene = dir.join("scene");
    let white = dir.join("white");
    blender_copy(&scene, false);
    blender_copy(&white, true);
    // Blender loaders fix near/far at 2 and 6; the procedural cameras sit at radius 3, so the
    // spheres (|p| < 1) lie within [2, 4].
    let cfg = write_config(&dir, "b.toml", "");
    let run = dir.join("run");
    ok(&cli(&[
        "fit",
        "--config",
        cfg.to_str().expect("utf8"),
        "--out",
        run.to_str().expect("utf8"),
        "--quiet",
        "--set",
        "data.kind=\"blender\"",
        "--set",
        &format!("data.path={}", scene.display()),
    ]));
    let trained = read_summary(&run).final_psnr;
    let json = ok(&cli(&[
        "eval",
        "--run",
        run.to_str().expect("utf8"),
        "--data",
        white.to_str().expect("utf8"),
        "--out",
        dir.join("w.json").to_str().expect("utf8"),
    ]));
    let report: serde_json::Value = serde_json::from_str(&json).expect("json");
    let white_psnr = report["psnr"].as_f64().expect("psnr");
    // The floor: the true val images scored against white.
    let truth =
        nerf_data::formats::blender::load_blender(&scene, Split::Val, &nerf_data::DataSection::default()).expect("val");
    let floor = truth
        .frames
        .iter()
        .map(|f| {
            nerf_core::eval::metrics::psnr(
                &f.image.composite([1.0; 3]).round_trip_8bit().pixels,
                &vec![1.0; 24 * 24 * 3],
            )
        })
        .sum::<f64>()
        / truth.frames.len() as f64;
    eprintln!("trained {trained:.2} dB, eval on white {white_psnr:.2} dB, white floor {floor:.2} dB");
    assert!(trained > TINY_VAL_PSNR_BAR - 2.0, "blender-format copy trains: {trained:.2} dB");
    assert!((white_psnr - floor).abs() < 1.5, "eval on white {white_psnr:.2} dB vs floor {floor:.2} dB");
    std::fs::remove_dir_all(&dir).ok();
}

/// The 400² preset on the real lego_400 for a few steps on CI's budget: it loads the 100
/// training images, sizes the 2^19 table, trains, and renders and scores a whole 400² val
/// frame (through a still-full occupancy grid, the most samples a frame marches), within a
/// bounded peak memory.
#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn lego_400_fits_a_few_steps_and_scores_a_full_val_frame() {
    let dir = scratch("lego-400");
    let run = dir.join("run");
    let data = common::configs().join("../../shared/data/nerf_synthetic/lego_400");
    let path = format!("data.path={:?}", data.to_str().expect("utf8"));
    let preset = common::configs().join("lego-400.toml");
    let mut args = vec!["fit", "--config", preset.to_str().expect("utf8"), "--out", run.to_str().expect("utf8")];
    let sets = [path.as_str(), "train.steps=6", "train.max_seconds=0", "eval.at_seconds=[]", "eval.val_images=1"];
    args.push("--quiet");
    for set in &sets {
        args.extend(["--set", set]);
    }
    ok(&cli(&args));
    let s = read_summary(&run);
    assert_eq!((s.width, s.height, s.steps), (400, 400, 6));
    assert!(s.final_psnr.is_finite() && s.final_psnr > 5.0, "{}", s.final_psnr);
    // The 12 levels' rows (4 913 … 2^19) × 2 features plus the MLPs, as the table pins.
    assert_eq!(s.params, 8_500_397, "parameters");
    let rss = s.peak_rss_mib.expect("peak RSS");
    assert!(rss < 3072.0, "peak RSS {rss} MiB");
    std::fs::remove_dir_all(&dir).ok();
}

/// The LLFF path end to end: a few steps on fern (NDC rays), then the spiral render.
#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn fern_trains_briefly_and_renders_a_spiral() {
    let fern = fern();
    let dir = scratch("fern");
    let cfg = write_config(&dir, "f.toml", "");
    let run = dir.join("run");
    ok(&cli(&[
        "fit",
        "--config",
        cfg.to_str().expect("utf8"),
        "--out",
        run.to_str().expect("utf8"),
        "--quiet",
        "--set",
        "data.kind=\"llff\"",
        "--set",
        &format!("data.path={}", fern.display()),
        "--set",
        "data.downscale=4",
        "--set",
        "train.steps=20",
        "--set",
        "eval.every=0",
        "--set",
        "model.nerf.raw_noise_std=1.0",
    ]));
    let s = read_summary(&run);
    assert_eq!((s.width, s.height), (126, 94), "images_8 downscaled by 4");
    let out = dir.join("spiral");
    ok(&cli(&[
        "render",
        "--run",
        run.to_str().expect("utf8"),
        "--path",
        "spiral",
        "--frames",
        "3",
        "--out",
        out.to_str().expect("utf8"),
    ]));
    for i in 0..3 {
        let img = nerf_data::ImageData::load(&out.join(format!("rgb_{i:03}.png"))).expect("frame");
        assert_eq!((img.width, img.height), (126, 94));
    }
    // Orbit on a forward-facing scene works too, but spiral on a 360° scene is refused.
    let blender = dir.join("b");
    blender_copy(&blender, false);
    let run2 = dir.join("run2");
    ok(&cli(&[
        "fit",
        "--config",
        cfg.to_str().expect("utf8"),
        "--out",
        run2.to_str().expect("utf8"),
        "--quiet",
        "--set",
        "data.kind=\"blender\"",
        "--set",
        &format!("data.path={}", blender.display()),
        "--set",
        "train.steps=2",
    ]));
    let bad = cli(&["render", "--run", run2.to_str().expect("utf8"), "--path", "spiral"]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("forward-facing"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn nerf_w_resumes_exactly_scores_the_right_half_and_renders_its_layers() {
    let dir = scratch("nerfw");
    let cfg = ngp_config(&dir);
    let nerfw = [
        "--set",
        "data.wild.enabled=true",
        "--set",
        "model.nerfw.appearance_dim=4",
        "--set",
        "model.nerfw.transient_dim=4",
        "--set",
        "model.nerfw.transient_warmup=10",
        "--set",
        "eval.appearance=\"left-half\"",
        "--set",
        "eval.appearance_steps=4",
        "--set",
        "eval.appearance_rays=128",
    ];
    let (straight, split) = fit_straight_and_resumed(&dir, &cfg, &nerfw);
    assert!(
        checkpoint_values(&straight) == checkpoint_values(&split),
        "latents, transient head and field resume exactly"
    );
    let nerf_core::models::SceneModelConfig::Ngp(shape) = read_info(&straight).model else { panic!("an ngp shape") };
    let w = &shape.field.nerfw;
    assert_eq!((w.images, w.appearance_dim, w.transient_dim), (24, 4, 4));
    // eval's left-half protocol reproduces the fit's final validation (same latent fits).
    let run = straight.to_str().expect("utf8");
    let json = ok(&cli(&["eval", "--run", run, "--split", "val"]));
    let report: serde_json::Value = serde_json::from_str(&json).expect("eval json");
    assert_eq!(report["appearance"], "left-half");
    let psnr = report["psnr"].as_f64().expect("psnr");
    assert!((psnr - read_summary(&straight).final_psnr).abs() < 1e-6, "eval agrees with the fit");
    // A checkpoint.json of format 1 (the model named by an `ngp` key, the grid by
    // `occupancy`) still loads, to the same scores.
    let info = write_format_one(&straight, true);
    let again: serde_json::Value =
        serde_json::from_str(&ok(&cli(&["eval", "--run", straight.to_str().expect("utf8"), "--split", "val"])))
            .expect("json");
    assert_eq!(again["psnr"].as_f64(), Some(psnr), "a format-1 checkpoint evaluates the same");
    std::fs::write(straight.join("checkpoint.json"), serde_json::to_string_pretty(&info).expect("text"))
        .expect("restore");
    let mean: serde_json::Value = serde_json::from_str(&ok(&cli(&[
        "eval",
        "--run",
        run,
        "--appearance",
        "mean",
        "--out",
        dir.join("m.json").to_str().expect("utf8"),
    ])))
    .expect("json");
    assert_eq!(mean["appearance"], "mean");
    assert_ne!(mean["psnr"], report["psnr"]);
    // Training cameras render with their own latents and both layers; novel ones without.
    let out = dir.join("train-render");
    ok(&cli(&["render", "--run", run, "--path", "split:train", "--out", out.to_str().expect("utf8")]));
    for name in ["rgb_000.png", "static_000.png", "transient_000.png", "static_023.png"] {
        assert!(out.join(name).is_file(), "{name}");
    }
    let orbit = dir.join("orbit");
    ok(&cli(&["render", "--run", run, "--path", "orbit", "--frames", "1", "--out", orbit.to_str().expect("utf8")]));
    assert!(orbit.join("rgb_000.png").is_file() && !orbit.join("static_000.png").exists());
    // Resuming on a scene with another number of training images is refused: the latent
    // table's size is part of the model's shape.
    let bad = cli(&["fit", "--resume", run, "--set", "train.steps=50", "--set", "data.views=20", "--force", "--quiet"]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("field.nerfw.images: 24 -> 20"), "{err}");
    // The latents need the ngp model.
    let bad = cli(&[
        "fit",
        "--config",
        cfg.to_str().expect("utf8"),
        "--set",
        "model.kind=\"nerf\"",
        "--set",
        "model.nerfw.appearance_dim=4",
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("model.nerfw.appearance_dim") && err.contains("ngp"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_wild_command_is_seeded_and_copies_val_untouched() {
    let dir = scratch("wildcmd");
    let scene = dir.join("scene");
    blender_copy(&scene, false);
    let (a, b, c) = (dir.join("a"), dir.join("b"), dir.join("c"));
    for out in [&a, &b] {
        let text = ok(&cli(&[
            "wild",
            "--data",
            scene.to_str().expect("utf8"),
            "--out",
            out.to_str().expect("utf8"),
            "--set",
            "data.wild.occluded_fraction=1.0",
        ]));
        assert!(text.contains("12 training images changed (12 with occluders"), "{text}");
    }
    ok(&cli(&[
        "wild",
        "--data",
        scene.to_str().expect("utf8"),
        "--out",
        c.to_str().expect("utf8"),
        "--set",
        "data.wild.seed=5",
    ]));
    let read = |d: &Path, name: &str| std::fs::read(d.join(name)).expect(name);
    for i in 0..12 {
        let name = format!("train/r_{i}.png");
        assert_eq!(read(&a, &name), read(&b, &name), "{name}: the same seed, the same bytes");
        assert_ne!(read(&a, &name), read(&scene, &name), "{name} changed");
        assert_ne!(read(&a, &name), read(&c, &name), "{name}: another seed differs");
    }
    for name in ["val/r_0.png", "val/r_1.png", "transforms_val.json", "transforms_train.json"] {
        assert_eq!(read(&a, name), read(&scene, name), "{name} copied byte for byte");
    }
    let manifest: nerf_data::WildManifest = serde_json::from_slice(&read(&a, "wild.json")).expect("wild.json");
    assert_eq!(manifest.frames.len(), 12);
    assert!((manifest.options.occluded_fraction - 1.0).abs() < 1e-6);
    // An existing output is never overwritten.
    let again = cli(&["wild", "--data", scene.to_str().expect("utf8"), "--out", a.to_str().expect("utf8")]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(!again.status.success() && err.contains("not empty"), "{err}");
    // Not a Blender folder; a frame without file_path (named, and nothing written).
    let refused = |data: &Path, out: &Path, needle: &str| {
        let r = cli(&["wild", "--data", data.to_str().expect("utf8"), "--out", out.to_str().expect("utf8")]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && err.contains(needle), "{err}");
    };
    refused(&scene.join("train"), &dir.join("d"), "is not a Blender scene folder");
    let broken = dir.join("broken");
    std::fs::create_dir_all(&broken).expect("mkdir");
    std::fs::write(
        broken.join("transforms_train.json"),
        r#"{"camera_angle_x": 0.7, "frames": [{"transform_matrix": []}]}"#,
    )
    .expect("json");
    refused(&broken, &dir.join("e"), "frame 0 has no file_path");
    assert!(!dir.join("e").join("wild.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// fern, or `None` (loudly) when ../shared is absent.
/// fern beside the checkout; tests that read it are ignored where the crate was built
/// without `../shared/data` (`tests/skips.rs`), so here it must exist.
fn fern() -> PathBuf {
    let fern = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/nerf_llff_data/fern");
    assert!(fern.exists(), "{} is missing", fern.display());
    fern
}

/// configs/fern-mpi.toml, small: images_8 ÷ 4 and 8 planes.
fn mpi_config(dir: &Path, fern: &Path) -> PathBuf {
    let text = std::fs::read_to_string(common::configs().join("fern-mpi.toml")).expect("preset");
    let p = dir.join("mpi.toml");
    let text = text
        .replace("path = \"../shared/data/nerf_llff_data/fern\"", &format!("path = \"{}\"", fern.display()))
        .replace("downscale = 2", "downscale = 4")
        .replace("planes = 32", "planes = 8");
    std::fs::write(&p, text).expect("config");
    p
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn an_mpi_fits_fern_resumes_exactly_evaluates_and_renders_a_spiral() {
    let fern = fern();
    let dir = scratch("mpi");
    let cfg = mpi_config(&dir, &fern);
    let (straight, split) = fit_straight_and_resumed(&dir, &cfg, &[]);
    let (ia, ib) = (read_info(&straight), read_info(&split));
    assert_eq!((ia.step, ib.step), (40, 40));
    let nerf_core::models::SceneModelConfig::Mpi(shape) = &ia.model else {
        panic!("the checkpoint stores the MPI's shape")
    };
    assert_eq!(serde_json::to_value(&ia.model).expect("json"), serde_json::to_value(&ib.model).expect("json"));
    assert_eq!(shape.geometry.planes(), 8);
    assert!(ia.state_values.is_empty() && ia.state_files.is_empty(), "an MPI has no state beside its weights");
    assert!(checkpoint_values(&straight) == checkpoint_values(&split), "20 + resume + 20 steps equal 40 steps");
    let json = ok(&cli(&["eval", "--run", straight.to_str().expect("utf8"), "--split", "val"]));
    let report: serde_json::Value = serde_json::from_str(&json).expect("eval json");
    let summary = read_summary(&straight);
    assert!((report["psnr"].as_f64().expect("psnr") - summary.final_psnr).abs() < 1e-6, "eval agrees with the fit");
    assert!(summary.final_psnr > 15.0, "40 steps reach only {:.2} dB", summary.final_psnr);
    let out = dir.join("spiral");
    ok(&cli(&[
        "render",
        "--run",
        straight.to_str().expect("utf8"),
        "--path",
        "spiral",
        "--frames",
        "2",
        "--out",
        out.to_str().expect("utf8"),
    ]));
    for i in 0..2 {
        let img = nerf_data::ImageData::load(&out.join(format!("rgb_{i:03}.png"))).expect("frame");
        assert_eq!((img.width, img.height), (126, 94));
        assert!(out.join(format!("depth_{i:03}.png")).is_file());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn the_stereo_network_trains_on_fern_triplets_and_predicts_the_held_out_views() {
    let fern = fern();
    let dir = scratch("stereo");
    let cfg = mpi_config(&dir, &fern);
    let run = dir.join("run");
    let out = ok(&cli(&[
        "stereo",
        "--config",
        cfg.to_str().expect("utf8"),
        "--out",
        run.to_str().expect("utf8"),
        "--quiet",
        "--set",
        "train.steps=3",
        "--set",
        "train.batch_size=512",
        "--set",
        "model.mpi.net_width=4",
    ]));
    assert!(out.contains("stereo: 3 steps"), "{out}");
    let report: nerf_cli::StereoReport =
        serde_json::from_str(&std::fs::read_to_string(run.join("stereo.json")).expect("stereo.json")).expect("typed");
    assert_eq!(report.steps, 3);
    assert!(report.psnr.is_some() && report.copy_psnr.is_some(), "{report:?}");
    // fern's held-out views are images 0, 8 and 16; each is predicted from its two nearest
    // training images.
    assert_eq!(report.views.len(), 3);
    let mean = |f: fn(&nerf_cli::StereoViewReport) -> f64| report.views.iter().map(f).sum::<f64>() / 3.0;
    assert!((report.psnr.expect("psnr") - mean(|v| v.psnr)).abs() < 1e-9, "the report's PSNR is its views' mean");
    for v in &report.views {
        // Three steps of a 4-channel network: the pipeline runs, the quality is the bench's.
        assert!(v.psnr.is_finite() && v.psnr > 0.0, "{v:?}");
        assert!(v.copy_psnr.is_finite() && v.copy_psnr > 10.0, "{v:?}");
        assert_ne!(v.reference, v.source);
        let png = run
            .join("stereo-val")
            .join(format!("{}.png", Path::new(&v.name).file_stem().expect("stem").to_string_lossy()));
        let img = nerf_data::ImageData::load(&png).expect("render");
        assert_eq!((img.width, img.height), (126, 94));
    }
    assert!(run.join("mpi-net.bpk").is_file() && run.join("metrics.jsonl").is_file());
    // The network is seeded: a second run scores the same.
    let again = dir.join("again");
    ok(&cli(&[
        "stereo",
        "--config",
        cfg.to_str().expect("utf8"),
        "--out",
        again.to_str().expect("utf8"),
        "--quiet",
        "--set",
        "train.steps=3",
        "--set",
        "train.batch_size=512",
        "--set",
        "model.mpi.net_width=4",
    ]));
    let second: nerf_cli::StereoReport =
        serde_json::from_str(&std::fs::read_to_string(again.join("stereo.json")).expect("stereo.json")).expect("typed");
    assert_eq!(second.psnr, report.psnr, "same seed, same network, same scores");
    // Another model kind is refused, naming the key.
    let bad = cli(&[
        "stereo",
        "--config",
        cfg.to_str().expect("utf8"),
        "--out",
        dir.join("bad").to_str().expect("utf8"),
        "--set",
        "model.kind=\"ngp\"",
    ]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("model.kind = \"mpi\""));
    // Fewer than three training images cannot make a triplet: refused, naming the count.
    let few = cli(&[
        "stereo",
        "--config",
        cfg.to_str().expect("utf8"),
        "--out",
        dir.join("few").to_str().expect("utf8"),
        "--set",
        "data.kind=\"procedural\"",
        "--set",
        "data.views=2",
        "--set",
        "data.image_size=16",
    ]);
    let err = String::from_utf8_lossy(&few.stderr);
    assert!(!few.status.success() && err.contains("at least 3 training images (it has 2)"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
