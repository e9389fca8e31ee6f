//! `nerf-cli sweep` end to end on tiny runs of the quickstart recipe: real runs judged
//! collapsed and slow, a 2 × 2 sweep (learning rate × seed) with a learning rate that collapses
//! the fit, a sweep killed mid-way and resumed, the Slurm array script run task by task, and
//! bad suites refused before anything runs.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::{assert_one_line_error, cli, configs, ok, s};

fn scratch(name: &str) -> PathBuf {
    common::scratch("sweep", name)
}

/// The quickstart recipe made tiny (16×16 views, a 2 × 32 MLP, 16 samples, a constant lr of
/// 1e-2), run for 200 steps (budget_steps, so that every machine does the same runs), 1–2 s
/// each. Measured (flex, seeds 0–7): final val PSNR 15.4–18.3 dB, 2.3–4.0 dB gained from step
/// 100 to 200; the best constant image scores 10.78 dB.
const TINY_SETS: &str = r#"["data.image_size=16", "data.views=8", "data.val_views=2", "model.nerf.width=32",
    "model.nerf.depth=2", "model.nerf.skips=[]", "model.nerf.color_width=16", "model.nerf.coarse_samples=16",
    "train.batch_size=128", "train.lr=1e-2", "train.lr_final_ratio=1.0", "eval.chunk=1024"]"#;

/// The learning rate that collapses the tiny quickstart fit: Adam's steps of ~lr kill the
/// softplus density in the first updates and the render is the white background (measured,
/// seed 0: 10.00 dB against the constant image's 10.78).
const COLLAPSING_LR: &str = "3.0";

/// A learning rate too small for 200 steps of the tiny fit: it ends within 1 dB of the constant
/// image but is still climbing fast (measured, seed 0: 6.59, 7.75, 10.55, 10.84 dB at steps
/// 50 to 200, +3.09 dB over the second half).
const SLOW_LR: &str = "3e-4";

fn write_suite(dir: &Path, name: &str, body: &str) -> PathBuf {
    let config = configs().join("quickstart.toml");
    let text = format!(
        "name = \"{name}\"\nbudget_steps = 200\neval_points = 4\n{body}\n[[runs]]\nlabel = \"tiny\"\n\
         config = {:?}\nset = {TINY_SETS}\n",
        config.to_str().expect("utf-8")
    );
    // Per-run keys (seeds, grid) follow the [[runs]] header, so `body` holds top-level keys
    // and `write_suite_run` appends run keys.
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).expect("suite");
    p
}

fn append(path: &Path, text: &str) {
    let mut t = std::fs::read_to_string(path).expect("suite");
    t.push_str(text);
    std::fs::write(path, t).expect("suite");
}

fn lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect()
}

fn outcome(dir: &Path, id: &str) -> serde_json::Value {
    let p = dir.join("runs").join(id).join("outcome.json");
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).expect("json")
}

#[test]
fn a_collapsing_learning_rate_is_judged_collapsed_and_a_slow_one_slow() {
    // The real thing, not a synthetic curve: the tiny quickstart fit at lr = COLLAPSING_LR ends
    // at the constant image's score (the white background), at 1e-2 well above it, and at
    // SLOW_LR near it too but still rising.
    let dir = scratch("collapse");
    let suite = write_suite(&dir, "collapse", "seeds = [0]");
    append(&suite, &format!("[runs.grid]\n\"train.lr\" = [1e-2, {SLOW_LR}, {COLLAPSING_LR}]\n"));
    let out = dir.join("out");
    let stdout = ok(&cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]));
    eprintln!("{stdout}");
    let good = outcome(&out, "tiny_lr-0-01_s0");
    let bad = outcome(&out, &format!("tiny_lr-{}_s0", COLLAPSING_LR.replace('.', "-")));
    let (g, gb) = (good["final_psnr"].as_f64().expect("final"), good["baseline_psnr"].as_f64().expect("baseline"));
    let (b, bb) = (bad["final_psnr"].as_f64().expect("final"), bad["baseline_psnr"].as_f64().expect("baseline"));
    eprintln!("lr 1e-2: {g:.2} dB (constant {gb:.2}); lr {COLLAPSING_LR}: {b:.2} dB (constant {bb:.2})");
    assert_eq!(bad["outcome"], "collapsed", "{bad}");
    assert!((b - bb).abs() < 1.0, "{bad}");
    assert_ne!(good["outcome"], "collapsed", "{good}");
    assert!(g > gb + 3.0, "{good}");
    assert_eq!(gb, bb, "the baseline depends on the data, not the run");
    // A collapse holds still; the slow run ends as low but climbs.
    assert!(bad["second_half_gain"].as_f64().expect("gain").abs() < 0.1, "{bad}");
    let slow = outcome(&out, "tiny_lr-0-0003_s0");
    assert_eq!(slow["outcome"], "slow", "{slow}");
    assert!(slow["final_psnr"].as_f64().expect("final") - gb < 1.0, "{slow}");
    assert!(slow["second_half_gain"].as_f64().expect("gain") > 1.0, "{slow}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_two_by_two_sweep_writes_results_table_and_pictures() {
    let dir = scratch("grid");
    let suite = write_suite(&dir, "grid", "seeds = [0, 1]\n[outcomes]\nstall_db = 0.0");
    append(&suite, &format!("[runs.grid]\n\"train.lr\" = [1e-2, {COLLAPSING_LR}]\n"));
    let out = dir.join("out");
    let stdout = ok(&cli(&["sweep", "--suite", s(&suite), "--out", s(&out), "--jobs", "2"]));
    let results = lines(&out.join("results.jsonl"));
    // Four runs, each validated at steps 50, 100, 150 and 200.
    let runs: std::collections::BTreeSet<String> =
        results.iter().map(|l| l["run"].as_str().expect("run").to_owned()).collect();
    assert_eq!(runs.len(), 4, "{runs:?}");
    for l in &results {
        assert!(l["seed"].as_i64().is_some_and(|s| s == 0 || s == 1), "{l}");
        assert!(l["grid"]["train.lr"].as_f64().is_some(), "{l}");
        assert!(l["elapsed_s"].as_f64().is_some() && l["val_psnr"].as_f64().is_some(), "{l}");
        assert!(l["steps"] == 200, "{l}");
        let collapsing = l["grid"]["train.lr"].as_f64() == Some(COLLAPSING_LR.parse().expect("lr"));
        assert_eq!(l["outcome"], if collapsing { "collapsed" } else { "ok" }, "{l}");
    }
    for run in &runs {
        assert_eq!(results.iter().filter(|l| l["run"] == run.as_str()).count(), 4, "{run}: {results:?}");
    }
    let table = std::fs::read_to_string(out.join("table.md")).expect("table");
    assert!(stdout.contains("| tiny lr=0.01 | 2 | 2 | 0 | 0 | 0 | 0 | 0 | 0 | 0 % |"), "{table}");
    assert!(table.contains(&format!("| tiny lr={COLLAPSING_LR} | 2 | 0 | 2 | 0 | 0 | 0 | 0 | 0 | 100 % |")), "{table}");
    if Path::new("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf").exists() {
        for stem in ["psnr_vs_time", "failure_rate", "final_psnr"] {
            for ext in ["svg", "png"] {
                let p = out.join(format!("{stem}.{ext}"));
                assert!(std::fs::metadata(&p).is_ok_and(|m| m.len() > 1000), "{}", p.display());
            }
        }
        let heat = std::fs::read_to_string(out.join("failure_rate.svg")).expect("svg");
        assert!(heat.contains("2/2") && heat.contains("0/2") && heat.contains("C2"), "the counts are drawn");
    } else {
        eprintln!("SKIPPED the pictures check: DejaVu Sans is not installed");
    }
    // The same suite with a collapse line no run clears and no rise that counts as one:
    // nothing trains again (the runs keep their files), every run is judged again and is now
    // collapsed, outcome.json included.
    let metrics = std::fs::read(out.join("runs/tiny_lr-0-01_s0/metrics.jsonl")).expect("metrics");
    let strict = std::fs::read_to_string(&suite)
        .expect("suite")
        .replace("stall_db = 0.0", "stall_db = 0.0\ncollapse_db = 60.0\nrise_db = 100.0");
    std::fs::write(&suite, strict).expect("suite");
    let stdout = ok(&cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]));
    assert_eq!(std::fs::read(out.join("runs/tiny_lr-0-01_s0/metrics.jsonl")).expect("metrics"), metrics);
    assert!(stdout.contains("| tiny lr=0.01 | 2 | 0 | 2 | 0 | 0 | 0 | 0 | 0 | 100 % |"), "{stdout}");
    assert_eq!(outcome(&out, "tiny_lr-0-01_s1")["outcome"], "collapsed");
    assert!(lines(&out.join("results.jsonl")).iter().all(|l| l["outcome"] == "collapsed"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_killed_sweep_resumes_where_it_stopped() {
    use std::os::unix::process::CommandExt;
    let dir = scratch("resume");
    let suite = write_suite(&dir, "resume", "seeds = [0, 1, 2]\n[outcomes]\nstall_db = 0.0");
    let out = dir.join("out");
    // The sweep in its own process group, killed (with its fit) once the first run has
    // finished: as Ctrl-C or a preempted job would.
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_nerf-cli"))
        .args(["sweep", "--suite", s(&suite), "--out", s(&out)])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .process_group(0)
        .spawn()
        .expect("sweep starts");
    let first = out.join("runs/tiny_s0/outcome.json");
    let started = Instant::now();
    while !first.exists() {
        assert!(started.elapsed() < Duration::from_secs(300), "the first run never finished");
        std::thread::sleep(Duration::from_millis(50));
    }
    let pgid = child.id() as i32;
    let killed =
        std::process::Command::new("kill").args(["-s", "KILL", "--", &format!("-{pgid}")]).status().expect("kill");
    assert!(killed.success());
    let _ = child.wait();
    let before = std::fs::read(&first).expect("outcome");
    let mtime = std::fs::metadata(&first).and_then(|m| m.modified()).expect("mtime");
    assert!(!out.join("runs/tiny_s2/outcome.json").exists(), "the kill came too late to test a resume");
    assert!(!out.join("results.jsonl").exists(), "a killed sweep wrote no results");

    let stdout = ok(&cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]));
    assert_eq!(std::fs::read(&first).expect("outcome"), before, "the finished run was kept");
    assert_eq!(std::fs::metadata(&first).and_then(|m| m.modified()).expect("mtime"), mtime);
    for seed in 0..3 {
        assert_eq!(outcome(&out, &format!("tiny_s{seed}"))["outcome"], "ok", "seed {seed}");
    }
    let results = lines(&out.join("results.jsonl"));
    assert!((0..3).all(|k| results.iter().any(|l| l["seed"] == k)), "{stdout}");
    // Every rerun run has one validation per eval point, not the killed attempt's as well.
    for seed in 0..3 {
        let n = results.iter().filter(|l| l["seed"] == seed).count();
        assert_eq!(n, 4, "seed {seed}: {n} validations");
    }
    // A changed config is not "finished": the runs are redone.
    append(&suite, "budget_steps = 150\n");
    let stdout = ok(&cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]));
    assert_ne!(std::fs::read(&first).expect("outcome"), before, "a stale run was kept: {stdout}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A scene run killed after a checkpoint (here: during its final validation, the last
/// checkpoint written and no summary) is resumed from that checkpoint by the next sweep, not
/// run again: its outcome records the step it resumed from, its final PSNR is the first
/// attempt's, and its log holds both attempts.
#[test]
fn a_killed_run_with_a_checkpoint_is_resumed_from_it() {
    let dir = scratch("resume-checkpoint");
    let suite = write_suite(&dir, "resumeck", "seeds = [3]\n[outcomes]\nstall_db = 0.0");
    let out = dir.join("out");
    ok(&cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]));
    let run = out.join("runs/tiny_s3");
    let first = outcome(&out, "tiny_s3");
    assert!(first.get("resumed_from").is_none(), "{first}");
    assert!(run.join("checkpoint.json").is_file(), "the run kept no checkpoint");
    for f in ["outcome.json", "summary.json"] {
        std::fs::remove_file(run.join(f)).expect(f);
    }
    let log_before = std::fs::read_to_string(out.join("logs/tiny_s3.log")).expect("log");
    ok(&cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]));
    let second = outcome(&out, "tiny_s3");
    assert_eq!(second["resumed_from"], 200, "{second}");
    assert_eq!(second["final_psnr"], first["final_psnr"]);
    assert_eq!(second["steps"], first["steps"]);
    let log = std::fs::read_to_string(out.join("logs/tiny_s3.log")).expect("log");
    assert!(
        log.starts_with(&log_before) && log.len() > log_before.len(),
        "the resumed attempt's log replaced the first"
    );
    // A resume the fit refuses (here: the checkpoint's weights file is gone) fails once, and
    // the next sweep starts the run over.
    std::fs::remove_file(run.join("outcome.json")).expect("outcome");
    std::fs::remove_file(run.join("summary.json")).expect("summary");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("info")).expect("json");
    std::fs::remove_file(run.join(info["weights"].as_str().expect("weights"))).expect("weights");
    assert!(!cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]).status.success(), "a refused resume fails");
    assert_eq!(outcome(&out, "tiny_s3")["outcome"], "error");
    ok(&cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]));
    let over = outcome(&out, "tiny_s3");
    assert!(over.get("resumed_from").is_none(), "{over}");
    assert_eq!(over["final_psnr"], first["final_psnr"], "a rerun from step 0 is the same run");
    // A stale fingerprint (another plan's run in the folder) is not resumed but run again.
    std::fs::remove_file(run.join("outcome.json")).expect("outcome");
    std::fs::remove_file(run.join("summary.json")).expect("summary");
    std::fs::write(out.join("logs/tiny_s3.fingerprint"), "another plan").expect("stamp");
    ok(&cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]));
    let third = outcome(&out, "tiny_s3");
    assert!(third.get("resumed_from").is_none(), "{third}");
    assert_eq!(third["final_psnr"], first["final_psnr"], "a rerun from step 0 is the same run");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_slurm_array_runs_the_same_tasks_and_collect_draws_them() {
    let dir = scratch("slurm");
    let suite = write_suite(&dir, "cluster", "seeds = [4, 5]\n[outcomes]\nstall_db = 0.0");
    let job = dir.join("job");
    let stdout = ok(&cli(&["sweep", "--suite", s(&suite), "--emit", "slurm", s(&job), "--jobs", "3"]));
    assert!(stdout.contains("2 runs as a Slurm array"), "{stdout}");
    let script = std::fs::read_to_string(job.join("sweep.sbatch")).expect("script");
    // Slurm opens the --output file before the script's own `mkdir` runs (found on a real
    // slurmd: "Could not open stdout file"): the folder exists once emitted.
    assert!(job.join("logs").is_dir(), "--emit slurm made no logs folder");
    let job_abs = job.canonicalize().expect("abs");
    for needle in [
        "#!/bin/bash\n".to_owned(),
        "#SBATCH --array=0-1%3\n".to_owned(),
        format!("#SBATCH --output={}/logs/slurm-%A_%a.out\n", job_abs.display()),
        format!("'{}' sweep --run-task \"${{SLURM_ARRAY_TASK_ID", env!("CARGO_BIN_EXE_nerf-cli")),
        format!("--out '{}'\n", job_abs.display()),
    ] {
        assert!(script.contains(&needle), "{needle:?} not in:\n{script}");
    }
    // Without --jobs the array is not capped.
    ok(&cli(&["sweep", "--suite", s(&suite), "--emit", "slurm", s(&dir.join("uncapped"))]));
    let uncapped = std::fs::read_to_string(dir.join("uncapped/sweep.sbatch")).expect("script");
    assert!(uncapped.contains("#SBATCH --array=0-1\n"), "{uncapped}");
    let tsv = std::fs::read_to_string(job.join("tasks.tsv")).expect("tsv");
    assert_eq!(tsv.lines().skip(1).collect::<Vec<_>>(), ["0\ttiny_s4\ttiny\t4\t", "1\ttiny_s5\ttiny\t5\t"]);
    // No Slurm here: run the script as Slurm would, once per array index (its #SBATCH lines are
    // comments to bash), from another folder.
    for i in 0..2 {
        let run = std::process::Command::new("bash")
            .arg(job.join("sweep.sbatch"))
            .env("SLURM_ARRAY_TASK_ID", i.to_string())
            .current_dir(std::env::temp_dir())
            .output()
            .expect("bash");
        let out = ok(&run);
        assert!(out.contains(&format!("task {i} (tiny_s{})", 4 + i)), "{out}");
    }
    // Without an array index the script refuses to run.
    let bare =
        std::process::Command::new("bash").arg(job.join("sweep.sbatch")).env_remove("SLURM_ARRAY_TASK_ID").output();
    assert!(!bare.expect("bash").status.success());
    let stdout = ok(&cli(&["sweep", "--collect", s(&job)]));
    assert!(stdout.contains("| tiny | 2 | 2 |"), "{stdout}");
    let results = lines(&job.join("results.jsonl"));
    assert!(results.iter().any(|l| l["seed"] == 4) && results.iter().any(|l| l["seed"] == 5));
    // An index past the plan is refused.
    let out = cli(&["sweep", "--run-task", "7", "--out", s(&job)]);
    assert_one_line_error(&out, "the plan has 2 tasks; there is no task 7");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_fit_that_fails_is_an_error_with_the_reason_the_process_gave() {
    // The config resolves (the plan accepts it) but the fit cannot read its scene: the task is
    // an `error` whose detail is nerf-cli's own error (written to the file the sweep names in
    // NERF_ERROR_FILE), not a line of the log that happens to start with `error:`.
    let dir = scratch("fails");
    let missing = dir.join("no-such-scene");
    let suite = write_suite(&dir, "fails", "seeds = [0]");
    append(&suite, &format!("[runs.grid]\n\"data.kind\" = [\"blender\"]\n\"data.path\" = [{:?}]\n", s(&missing)));
    let out = dir.join("out");
    let res = cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]);
    assert!(!res.status.success(), "a sweep with an error exits non-zero");
    let runs: Vec<_> = std::fs::read_dir(out.join("runs")).expect("runs").flatten().collect();
    assert_eq!(runs.len(), 1);
    let id = runs[0].file_name().to_string_lossy().into_owned();
    let record = outcome(&out, &id);
    assert_eq!(record["outcome"], "error", "{record}");
    let detail = record["detail"].as_str().expect("detail");
    assert!(detail.contains("no-such-scene"), "{detail}");
    let reason = std::fs::read_to_string(out.join("logs").join(format!("{id}.error"))).expect("the error file");
    assert!(detail.contains(reason.trim()), "{detail} / {reason}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_suites_are_refused_before_anything_runs() {
    let dir = scratch("bad");
    let cases: [(&str, &str, &str); 13] = [
        ("seeds = [0]\nrepeats = 3", "", "bad0.toml line 5: unknown field `repeats`"),
        ("budget_seconds = 5", "", "give budget_seconds or budget_steps, not both"),
        ("seeds = []", "", "no seeds"),
        ("", "[runs.grid]\n\"train.lr\" = []\n", "grid key `train.lr` has no values"),
        ("", "[runs.grid]\n\"train.nonsense\" = [1]\n", "nonsense"),
        ("seeds = 1", "[runs.grid]\n\"train.lr\" = [[1e-3, 2e-3]]\n", "[0.001, 0.002] is not a single value"),
        ("seeds = 1", "budget_steps = 0\n", "run `tiny`: budget_steps must be ≥ 1"),
        ("seeds = 1", "budget_steps = -5\n", "bad7.toml line 11: invalid value: integer `-5`"),
        ("seeds = 1\n[outcomes]\ncollapse_db = -1.0", "", "[outcomes] collapse_db = -1 must be ≥ 0"),
        ("seeds = 1\n[outcomes]\nstall_db = nan", "", "[outcomes] stall_db = NaN must be ≥ 0"),
        ("seeds = 1\n[outcomes]\nrise_db = -0.5", "", "[outcomes] rise_db = -0.5 must be ≥ 0"),
        ("seeds = 1\n[outcomes]\ndegrade_db = -1.0", "", "[outcomes] degrade_db = -1 must be ≥ 0"),
        // The suite type is the bench's: its bench-only key is refused by name.
        ("seeds = 1", "reference = \"r.py\"\n", "run `tiny`: reference is a `nerf-cli bench` key"),
    ];
    for (i, (top, run, needle)) in cases.iter().enumerate() {
        let suite = write_suite(&dir, &format!("bad{i}"), top);
        append(&suite, run);
        let out = dir.join(format!("out{i}"));
        let res = cli(&["sweep", "--suite", s(&suite), "--out", s(&out)]);
        assert_one_line_error(&res, needle);
        assert!(!out.join("runs").exists(), "case {i}: nothing ran");
    }
    assert_one_line_error(&cli(&["sweep", "--collect", s(&dir)]), "holds no sweep plan");
    // A budget of seconds must be a positive, finite number: the budget_steps line of
    // write_suite is replaced, so the suite has only this budget.
    for (i, bad) in ["0", "-2.5", "inf"].iter().enumerate() {
        let suite = write_suite(&dir, &format!("seconds{i}"), "seeds = 1");
        let text = std::fs::read_to_string(&suite).expect("suite");
        std::fs::write(&suite, text.replace("budget_steps = 200", &format!("budget_seconds = {bad}"))).expect("suite");
        let res = cli(&["sweep", "--suite", s(&suite), "--out", s(&dir.join("seconds"))]);
        assert_one_line_error(&res, "must be > 0");
    }
    // --emit knows one format; nothing is written for another.
    let suite = write_suite(&dir, "emit", "seeds = 1");
    let target = dir.join("pbs");
    let res = cli(&["sweep", "--suite", s(&suite), "--emit", "pbs", s(&target)]);
    assert_one_line_error(&res, "--emit pbs: the one format is `slurm`");
    assert!(!target.exists(), "--emit pbs wrote nothing");
    std::fs::remove_dir_all(&dir).ok();
}
