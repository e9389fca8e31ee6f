//! Mutational fuzzing of the three parsers that read files a user (or an attacker on the same
//! machine) can hand the commands: the suite file (`bench` and `sweep`), the camera-path JSON
//! (`render --path`, the viewer) and a scene run's `checkpoint.json` (every command that opens
//! a run). Each target starts from valid inputs (the repository's suites, a camera path, a real
//! checkpoint) and feeds seeded mutations (flipped and deleted bytes, truncations, splices,
//! hostile tokens: 2⁶⁴, −1, 1e308, NaN, `../`, a newline) to the parser: it must answer `Ok`
//! or `Err`, never panic or abort, and what it accepts must hold its documented bounds.
//!
//! Bounded for CI: each target stops after [`CASES`] inputs or [`SECONDS`], whichever comes
//! first, and says how many it ran. The mutations are seeded: a failure names its case, and
//! reruns the same input.

mod common;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::prelude::Device;
use nerf_cli::run::scene_checkpoint::{load_scene_model, read_info};
use nerf_cli::suite::{MAX_EVAL_POINTS, read_suite};
use nerf_cli::sweep::suite::{MAX_SEEDS, load_sweep_suite};
use nerf_cli::view::camera_path::{CameraPath, MAX_PATH_CAMERAS};
use nerf_data::Rng;

/// The repository's root.
fn repo_root() -> PathBuf {
    common::configs().parent().expect("the repository").to_path_buf()
}

/// Inputs per target, at most.
const CASES: usize = 20_000;
/// Seconds per target, at most.
const SECONDS: f64 = 15.0;

/// Tokens a careless or hostile edit puts into a file.
const TOKENS: [&str; 16] = [
    "18446744073709551616",
    "4294967295",
    "-1",
    "0",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "\"../../escape\"",
    "\"\"",
    "\n",
    "[",
    "{",
    "\"",
    "1099511627776",
    "\u{0}",
];

/// One seeded mutation of `input`.
fn mutate(input: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut out = input.to_vec();
    for _ in 0..1 + rng.below(3) {
        let at = if out.is_empty() { 0 } else { rng.below(out.len()) };
        match rng.below(6) {
            0 if !out.is_empty() => out[at] ^= 1 << rng.below(8),
            1 if !out.is_empty() => {
                out.remove(at);
            }
            2 => out.truncate(at),
            3 => {
                let token = TOKENS[rng.below(TOKENS.len())];
                out.splice(at..at, token.bytes());
            }
            4 if !out.is_empty() => {
                // Replace the number (or word) at `at` with a token.
                let end =
                    (at..out.len()).find(|&i| !out[i].is_ascii_alphanumeric() && out[i] != b'.').unwrap_or(out.len());
                let token = TOKENS[rng.below(TOKENS.len())];
                out.splice(at..end, token.bytes());
            }
            _ if !out.is_empty() => {
                let from = rng.below(out.len());
                let len = rng.below(out.len() - from + 1).min(64);
                let piece: Vec<u8> = out[from..from + len].to_vec();
                out.splice(at..at, piece);
            }
            _ => {}
        }
    }
    out
}

/// Runs `target` on mutations of `corpus` until the bounds; panics naming the first input
/// that panicked.
fn fuzz(name: &str, corpus: &[Vec<u8>], seed: u64, mut target: impl FnMut(&[u8])) -> usize {
    let started = Instant::now();
    let mut rng = Rng::new(seed, 0x6675_7a7a); // stream "fuzz"
    let mut cases = 0;
    while cases < CASES && started.elapsed().as_secs_f64() < SECONDS {
        let input = mutate(&corpus[cases % corpus.len()], &mut rng);
        if catch_unwind(AssertUnwindSafe(|| target(&input))).is_err() {
            panic!("{name}: case {cases} (seed {seed}) panicked on:\n{}", String::from_utf8_lossy(&input));
        }
        cases += 1;
    }
    eprintln!("{name}: {cases} mutated inputs in {:.1} s, no panic", started.elapsed().as_secs_f64());
    cases
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nerf-fuzz-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

#[test]
fn the_suite_parser_refuses_or_bounds_every_mutation() {
    let mut corpus = Vec::new();
    for folder in ["configs/bench", "configs/sweeps"] {
        for entry in std::fs::read_dir(repo_root().join(folder)).expect("suites").flatten() {
            corpus.push(std::fs::read(entry.path()).expect("suite"));
        }
    }
    assert!(corpus.len() >= 10);
    let dir = scratch("suite");
    let path = dir.join("suite.toml");
    let mut accepted = 0;
    let cases = fuzz("suite", &corpus, 1, |input| {
        std::fs::write(&path, input).expect("write");
        if let Ok(suite) = read_suite(&path) {
            accepted += 1;
            assert!((1..=MAX_EVAL_POINTS).contains(&suite.eval_points));
        }
        let _ = nerf_cli::load_suite(&path);
        if let Ok(suite) = load_sweep_suite(&path) {
            for run in &suite.runs {
                assert!(run.seeds.as_ref().or(suite.seeds.as_ref()).is_none_or(|s| s.len() <= MAX_SEEDS));
            }
        }
    });
    eprintln!("suite: {accepted} accepted");
    assert!(cases >= 100 && accepted > 0, "{cases} cases, {accepted} accepted");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_camera_path_parser_refuses_or_bounds_every_mutation() {
    let cam =
        |z: f32| format!(r#"{{"camera_to_world": [1,0,0,0, 0,1,0,0, 0,0,1,{z}, 0,0,0,1], "fov": 50, "aspect": 1.5}}"#);
    let path = format!(
        r#"{{"camera_type": "perspective", "render_width": 64, "render_height": 48, "fps": 24, "seconds": 2,
            "keyframes": [], "camera_path": [{}, {}, {}]}}"#,
        cam(3.0),
        cam(2.5),
        cam(2.0)
    );
    assert!(CameraPath::parse(path.as_bytes(), "seed").is_ok(), "the corpus is valid");
    let mut accepted = 0;
    let cases = fuzz("camera path", &[path.into_bytes()], 2, |input| {
        if let Ok(p) = CameraPath::parse(input, "fuzz") {
            accepted += 1;
            assert!(!p.camera_path.is_empty() && p.camera_path.len() <= MAX_PATH_CAMERAS);
            // Every camera it accepts can be rendered: finite, with a proper rotation.
            assert_eq!(p.cameras().len(), p.camera_path.len());
        }
    });
    eprintln!("camera path: {accepted} accepted");
    assert!(cases >= 100 && accepted > 0, "{cases} cases, {accepted} accepted");
}

/// A real scene run's directory: a 2-step quickstart-ngp fit.
fn fitted_run(dir: &Path) -> PathBuf {
    let run = dir.join("run");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_nerf-cli"))
        .current_dir(repo_root())
        .args(["fit", "--config", "configs/quickstart-ngp.toml", "--out"])
        .arg(&run)
        .args(["--quiet", "--set", "train.steps=2"])
        .output()
        .expect("nerf-cli runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    run
}

#[test]
fn the_checkpoint_reader_refuses_or_loads_every_mutation() {
    let dir = scratch("checkpoint");
    let run = fitted_run(&dir);
    let file = run.join("checkpoint.json");
    let original = std::fs::read(&file).expect("checkpoint.json");
    assert!(load_scene_model(&run, &Device::flex()).is_ok(), "the corpus is valid");
    // And as a checkpoint written before shapes had a checksum: its shape is bounded by the
    // method's own checks instead.
    let mut legacy: serde_json::Value = serde_json::from_slice(&original).expect("json");
    legacy.as_object_mut().expect("object").remove("model_checksum");
    // Its grid is not a parameter: the shape's own bounds refuse it before it is allocated.
    let mut huge = legacy.clone();
    huge["model"]["grid_resolution"] = serde_json::json!(100_000);
    std::fs::write(&file, serde_json::to_vec(&huge).expect("json")).expect("write");
    let e = load_scene_model(&run, &Device::flex()).expect_err("a grid of 10^15 cells").to_string();
    assert!(e.contains("grid_resolution = 100000 is outside 1..=512"), "{e}");
    let legacy = serde_json::to_vec_pretty(&legacy).expect("json");
    let device = Device::flex();
    let (mut read, mut loaded) = (0, 0);
    let cases = fuzz("checkpoint.json", &[original, legacy], 3, |input| {
        std::fs::write(&file, input).expect("write");
        if read_info(&run).is_ok() {
            read += 1;
            // What the reader accepts is built only after its checks (the shape's checksum,
            // the files' checksums, the shape's bounds, the parameter count against the
            // memory there is).
            loaded += usize::from(load_scene_model(&run, &device).is_ok());
        }
    });
    eprintln!("checkpoint.json: {read} read, {loaded} loaded");
    assert!(cases >= 50 && read > 0, "{cases} cases, {read} read");
    std::fs::remove_dir_all(&dir).ok();
}
