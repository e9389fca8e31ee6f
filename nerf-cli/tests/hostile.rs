//! Hostile and careless input to the bench, the sweep, render, export and a closed pipe: each
//! is refused with one clear error line (or ends quietly, for the pipe), before anything is
//! allocated for it or anything outside the command's folder is written or deleted.

mod common;

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};

use common::{assert_one_line_error, cli, configs, s};

fn scratch(name: &str) -> std::path::PathBuf {
    common::scratch("hostile", name)
}

/// Fits quickstart-ngp for 4 steps into `run` (a small scene run with a checkpoint).
fn fit_tiny_ngp(run: &Path) {
    let preset = configs().join("quickstart-ngp.toml");
    let fitted = cli(&["fit", "--config", s(&preset), "--out", s(run), "--quiet", "--set", "train.steps=4"]);
    assert!(fitted.status.success(), "{}", String::from_utf8_lossy(&fitted.stderr));
}

/// A bench or sweep suite in `dir` over the image preset, with `head` (TOML) and `runs`.
fn suite(dir: &Path, head: &str, runs: &[&str]) -> std::path::PathBuf {
    let config = configs().join("image-pe.toml");
    let mut text = format!("{head}\n");
    for label in runs {
        text.push_str(&format!("[[runs]]\nlabel = {label:?}\nconfig = {:?}\n", s(&config)));
    }
    let path = dir.join("suite.toml");
    std::fs::write(&path, text).expect("suite");
    path
}

#[test]
fn bench_suites_whose_names_would_collide_or_escape_are_refused() {
    let dir = scratch("bench");
    let victim = dir.join("victim");
    std::fs::create_dir_all(&victim).expect("victim");
    std::fs::write(victim.join("keep.txt"), "x").expect("keep");
    let cases = [
        (
            r#"name = "b"
budget_seconds = 1"#,
            vec!["A", "a"],
            "would both write runs/a",
        ),
        (
            r#"name = "b"
budget_seconds = 1"#,
            vec!["x", ""],
            "names no folder",
        ),
        (&*format!("name = {:?}\nbudget_seconds = 1", s(&victim)), vec!["x"], "cannot name a file"),
        (
            r#"name = "b"
budget_seconds = 1
eval_points = 1099511627776"#,
            vec!["x"],
            "eval_points",
        ),
    ];
    for (head, runs, needle) in cases {
        let path = suite(&dir, head, &runs);
        let out = cli(&["bench", "--suite", s(&path), "--out", s(&dir.join("out"))]);
        assert_one_line_error(&out, needle);
    }
    assert!(victim.join("keep.txt").is_file(), "nothing outside the bench folder was touched");
    assert!(!dir.join("out").join("runs").exists(), "refused before any run started");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sweep_suites_with_escaping_names_or_absurd_counts_are_refused_without_aborting() {
    let dir = scratch("sweep");
    let cases = [
        ("name = \"../../escape\"\nbudget_steps = 5\nseeds = 2", "cannot name a file"),
        ("name = \"demo\\necho INJECTED > F\\n#\"\nbudget_steps = 5\nseeds = 2", "cannot name a file"),
        ("name = \"s\"\nbudget_steps = 5\nseeds = 4294967295", "seeds; at most"),
        ("name = \"s\"\nbudget_steps = 5\nseeds = 2\neval_points = 1099511627776", "eval_points"),
    ];
    for (head, needle) in cases {
        let path = suite(&dir, head, &["x"]);
        let out = cli(&["sweep", "--suite", s(&path), "--out", s(&dir.join("out"))]);
        assert_one_line_error(&out, needle);
        let slurm = cli(&["sweep", "--suite", s(&path), "--emit", "slurm", s(&dir.join("slurm"))]);
        assert_one_line_error(&slurm, needle);
    }
    assert!(!dir.join("F").exists() && !dir.join("slurm").join("sweep.sbatch").exists());
    // A label with no letter or digit makes an empty task id: `runs/` itself.
    let path = suite(&dir, "name = \"s\"\nbudget_steps = 5", &["x", ""]);
    assert_one_line_error(&cli(&["sweep", "--suite", s(&path), "--out", s(&dir.join("out"))]), "cannot name a file");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_plan_whose_task_ids_escape_is_refused_when_read_back() {
    let dir = scratch("plan");
    let path = suite(&dir, "name = \"s\"\nbudget_steps = 5\nseeds = 1", &["x"]);
    let out = dir.join("sweep");
    let emitted = cli(&["sweep", "--suite", s(&path), "--emit", "slurm", s(&out)]);
    assert!(emitted.status.success(), "{}", String::from_utf8_lossy(&emitted.stderr));
    let victim = dir.join("victim2");
    std::fs::create_dir_all(&victim).expect("victim");
    std::fs::write(victim.join("keep.txt"), "x").expect("keep");
    let plan_path = out.join("plan.json");
    let mut plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan_path).expect("plan")).expect("json");
    plan["tasks"][0]["id"] = serde_json::json!("../../victim2");
    std::fs::write(&plan_path, plan.to_string()).expect("write");
    let run = cli(&["sweep", "--run-task", "0", "--out", s(&out)]);
    assert_one_line_error(&run, "cannot name a file");
    assert!(victim.join("keep.txt").is_file(), "the victim folder is untouched");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn render_frames_are_bounded_and_export_refuses_one_file_for_two_outputs() {
    let dir = scratch("outputs");
    let frames = cli(&["render", "--run", s(&dir), "--frames", "1000000000000"]);
    assert_eq!(frames.status.code(), Some(2), "a usage error, not an abort");
    assert!(String::from_utf8_lossy(&frames.stderr).contains("--frames"));
    let f = dir.join("F.ply");
    let both = cli(&["export", "--run", s(&dir), "--mesh", s(&f), "--pointcloud", s(&f)]);
    assert_one_line_error(&both, "both name");
    let spelled = cli(&["export", "--run", s(&dir), "--mesh", s(&f), "--pointcloud", s(&dir.join(".").join("F.ply"))]);
    assert_one_line_error(&spelled, "both name");
    // A count a typo blows up, or one that asks for nothing, is a usage error naming the flag
    // (not a run that goes on, nor a message about the surface).
    for (flag, value) in [("--points", "0"), ("--points", "1000000000000"), ("--smooth", "1000000000")] {
        let out = cli(&["export", "--run", s(&dir), "--pointcloud", s(&f), flag, value]);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: a usage error");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(flag) && !stderr.contains("surface"), "{flag} {value}: {stderr}");
    }
    assert!(!f.exists(), "nothing was written");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn usage_errors_exit_2_and_other_failures_exit_1_as_docs_cli_md_says() {
    let dir = scratch("exit");
    for args in [vec!["fit"], vec!["eval", "--nonsense"], vec!["render", "--run", s(&dir), "--frames", "0"]] {
        let out = cli(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
    let failed = cli(&["eval", "--run", s(&dir.join("no-such-run"))]);
    assert_eq!(failed.status.code(), Some(1));
    assert_one_line_error(&failed, "no-such-run");
    let docs = std::fs::read_to_string(configs().join("../docs/cli.md")).expect("docs/cli.md");
    let docs = docs.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(docs.contains("exits 2 for a usage error") && docs.contains("1 for any other failure"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn inspect_writes_nothing_unasked() {
    let dir = scratch("inspect");
    let fern = configs().join("../../shared/data/nerf_llff_data/fern");
    let out = Command::new(env!("CARGO_BIN_EXE_nerf-cli"))
        .current_dir(&dir)
        .args(["inspect", "--data", s(&fern)])
        .output()
        .expect("nerf-cli runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("give --out FILE.png"));
    let written: Vec<_> = std::fs::read_dir(&dir).expect("dir").collect();
    assert!(written.is_empty(), "inspect wrote {written:?} into its working directory");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn a_closed_pipe_ends_the_command_quietly() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nerf-cli"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["inspect", "--data", s(&configs().join("../../shared/data/nerf_llff_data/fern"))])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("nerf-cli runs");
    // The reader goes away before the command has printed anything (`| head -c 0`).
    drop(child.stdout.take());
    let mut stderr = String::new();
    child.stderr.take().expect("stderr").read_to_string(&mut stderr).expect("read");
    let status = child.wait().expect("wait");
    assert!(!stderr.contains("panicked") && !stderr.contains("Broken pipe"), "{stderr}");
    assert_ne!(status.code(), Some(101), "no panic exit: {stderr}");
}

#[test]
fn a_run_directory_being_written_is_refused_to_a_second_writer() {
    let dir = scratch("lock");
    let run = dir.join("run");
    fit_tiny_ngp(&run);
    assert!(!run.join(".lock").exists(), "a finished fit releases its lock");
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics");
    // Process 1 always runs: the lock names a live writer.
    std::fs::write(run.join(".lock"), "1\n").expect("lock");
    let second = cli(&["fit", "--resume", s(&run), "--set", "train.steps=8", "--quiet"]);
    assert_one_line_error(&second, "being written by process 1 ");
    assert_eq!(std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics"), metrics, "nothing written");
    // A killed writer's lock (no process has pid 4194304) is taken over.
    std::fs::write(run.join(".lock"), "4194304\n").expect("lock");
    let resumed = cli(&["fit", "--resume", s(&run), "--set", "train.steps=8", "--quiet"]);
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    assert!(!run.join(".lock").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_edited_model_shape_in_a_checkpoint_is_refused_before_it_is_built() {
    let dir = scratch("shape");
    let run = dir.join("run");
    fit_tiny_ngp(&run);
    let path = run.join("checkpoint.json");
    let original: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).expect("info")).expect("json");
    assert!(original["model_checksum"].is_string(), "the shape's checksum is recorded");
    // A grid of 10¹⁵ cells: refused by the shape's checksum, before anything is allocated.
    let mut edited = original.clone();
    edited["model"]["grid_resolution"] = serde_json::json!(100_000);
    std::fs::write(&path, edited.to_string()).expect("write");
    for args in
        [vec!["eval", "--run", s(&run)], vec!["export", "--run", s(&run), "--pointcloud", s(&dir.join("p.ply"))]]
    {
        assert_one_line_error(&cli(&args), "does not match the checksum");
    }
    // A checkpoint from before the checksum (none recorded) is bounded by its parameter count.
    let mut old = original.clone();
    old.as_object_mut().expect("object").remove("model_checksum");
    old["model"]["field"]["density_width"] = serde_json::json!(1_000_000_000u64);
    std::fs::write(&path, old.to_string()).expect("write");
    assert_one_line_error(&cli(&["eval", "--run", s(&run)]), "parameters, more than the");
    // Restored, it loads.
    std::fs::write(&path, original.to_string()).expect("write");
    assert!(cli(&["eval", "--run", s(&run)]).status.success());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_edited_config_toml_is_refused_by_the_readers_and_the_resume_naming_the_keys() {
    let dir = scratch("edited");
    let run = dir.join("run");
    fit_tiny_ngp(&run);
    let path = run.join("config.toml");
    let original = std::fs::read_to_string(&path).expect("config.toml");
    let edited = original.replacen("log_every = 25", "log_every = 5", 1);
    assert_ne!(edited, original, "the config names its log interval");
    std::fs::write(&path, &edited).expect("edit");
    for args in [vec!["eval", "--run", s(&run)], vec!["render", "--run", s(&run), "--frames", "1"]] {
        let out = cli(&args);
        assert_one_line_error(
            &out,
            "config.toml differs from the config its checkpoint was trained with in 1 key(s): train.log_every: 25 -> 5",
        );
    }
    // A resume does not ignore the edit: it is refused, unless the --set given asks for it.
    let resume = cli(&["fit", "--resume", s(&run), "--set", "train.steps=6", "--quiet"]);
    assert_one_line_error(
        &resume,
        "config.toml differs from the checkpoint's config in 1 key(s): train.log_every: 25 -> 5",
    );
    let asked = cli(&[
        "fit",
        "--resume",
        s(&run),
        "--set",
        "train.steps=6",
        "--set",
        "train.log_every=5",
        "--force",
        "--quiet",
    ]);
    assert!(asked.status.success(), "{}", String::from_utf8_lossy(&asked.stderr));
    // Steps are what a resume may change: an edit of train.steps alone is no edit.
    let steps = std::fs::read_to_string(&path).expect("config.toml").replace("\nsteps = 6\n", "\nsteps = 9\n");
    assert!(steps.contains("\nsteps = 9\n"), "the resume wrote steps = 6");
    std::fs::write(&path, steps).expect("edit");
    assert!(cli(&["eval", "--run", s(&run)]).status.success());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_relative_data_path_that_names_other_data_from_another_folder_is_refused() {
    let dir = scratch("datapath");
    let (here, there) = (dir.join("here"), dir.join("there"));
    for (folder, size) in [(&here, 16), (&there, 24)] {
        std::fs::create_dir_all(folder).expect("dir");
        image::RgbImage::from_fn(size, size, |x, y| image::Rgb([(x * 9) as u8, (y * 9) as u8, 90]))
            .save(folder.join("photo.png"))
            .expect("png");
    }
    let run = dir.join("run");
    let preset = configs().join("image-pe.toml");
    let in_folder = |cwd: &Path, args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_nerf-cli")).current_dir(cwd).args(args).output().expect("nerf-cli runs")
    };
    let fit_args = ["fit", "--config", s(&preset), "--out", s(&run), "--quiet"];
    let sets = ["--set", "data.path=\"photo.png\"", "--set", "train.steps=3"];
    let fitted = in_folder(&here, &[&fit_args[..], &sets].concat());
    assert!(fitted.status.success(), "{}", String::from_utf8_lossy(&fitted.stderr));
    let data: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("data.json")).expect("data.json")).expect("json");
    assert!(data["path"].as_str().is_some_and(|p| p.ends_with("here/photo.png")), "{data}");
    // From the folder it was fitted in, eval reads it; from another, where photo.png is
    // another image, it is refused naming both.
    assert!(in_folder(&here, &["eval", "--run", s(&run)]).status.success());
    let elsewhere = in_folder(&there, &["eval", "--run", s(&run)]);
    assert_one_line_error(&elsewhere, "another scene");
    let said = String::from_utf8_lossy(&elsewhere.stderr);
    assert!(said.contains("here/photo.png") && said.contains("there/photo.png"), "{said}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A quickstart fit into `run` with no checkpoint due before its last step, stopped by
/// `signal` (`kill -SIGNAL`) once it has logged `steps` steps: its exit code, its stderr.
#[cfg(target_os = "linux")]
fn fit_stopped_by(run: &Path, signal: &str, steps: usize) -> (Option<i32>, String) {
    let preset = configs().join("quickstart.toml");
    let sets = ["--set", "train.steps=100000", "--set", "train.checkpoint_every=0", "--set", "train.log_every=1"];
    let mut child = Command::new(env!("CARGO_BIN_EXE_nerf-cli"))
        .args([&["fit", "--config", s(&preset), "--out", s(run), "--quiet"][..], &sets].concat())
        .stderr(Stdio::piped())
        .spawn()
        .expect("fit starts");
    let started = std::time::Instant::now();
    while std::fs::read_to_string(run.join("metrics.jsonl")).map_or(0, |t| t.lines().count()) < steps {
        assert!(started.elapsed().as_secs() < 120, "the fit logged no steps");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let pid = child.id().to_string();
    assert!(Command::new("kill").args([signal, &pid]).status().expect("kill").success());
    let mut stderr = String::new();
    child.stderr.take().expect("stderr").read_to_string(&mut stderr).expect("read");
    (child.wait().expect("wait").code(), stderr)
}

/// SIGTERM (what Slurm sends a task it requeues, preempts or times out) is taken as Ctrl-C: the
/// step under way is checkpointed and the fit exits 130, so a requeued sweep task resumes.
#[test]
#[cfg(target_os = "linux")]
fn sigterm_checkpoints_the_step_as_ctrl_c_does() {
    let dir = scratch("sigterm");
    let run = dir.join("run");
    let (code, stderr) = fit_stopped_by(&run, "-TERM", 2);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("interrupted after step"), "{stderr}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("a checkpoint"))
            .expect("json");
    assert!(info["step"].as_u64().expect("step") >= 2, "{info}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
#[cfg(target_os = "linux")]
fn ctrl_c_checkpoints_the_step_and_a_run_without_one_or_its_summary_resumes() {
    let dir = scratch("interrupt");
    let run = dir.join("run");
    // Once a few steps are logged (no checkpoint is due before the last), Ctrl-C.
    let (code, stderr) = fit_stopped_by(&run, "-INT", 3);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("interrupted after step") && stderr.contains("fit --resume"), "{stderr}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("a checkpoint"))
            .expect("json");
    let step = info["step"].as_u64().expect("step");
    assert!(step >= 3, "the checkpoint is of the step under way: {step}");
    // It resumes from there.
    let more = format!("train.steps={}", step + 2);
    let resumed = cli(&["fit", "--resume", s(&run), "--set", &more, "--quiet"]);
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    // Killed during the final validation: the summary is missing, and a resume writes it.
    std::fs::remove_file(run.join("summary.json")).expect("summary");
    let finish = cli(&["fit", "--resume", s(&run), "--quiet"]);
    assert!(finish.status.success(), "{}", String::from_utf8_lossy(&finish.stderr));
    assert!(String::from_utf8_lossy(&finish.stderr).contains("finishing them"));
    assert!(run.join("summary.json").is_file());
    // Killed before its first checkpoint: the run starts again from step 0.
    for f in std::fs::read_dir(&run).expect("run").flatten() {
        let name = f.file_name().to_string_lossy().into_owned();
        if name != "config.toml" && name != "metrics.jsonl" && name != "data.json" {
            std::fs::remove_file(f.path()).expect("rm");
        }
    }
    let again = cli(&["fit", "--resume", s(&run), "--set", "train.steps=3", "--quiet"]);
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    assert!(String::from_utf8_lossy(&again.stderr).contains("starting it again from step 0"));
    let lines = std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics");
    assert!(lines.lines().next().is_some_and(|l| l.contains("\"step\":1,") || l.contains("\"step\":1}")), "{lines}");
    std::fs::remove_dir_all(&dir).ok();
}
