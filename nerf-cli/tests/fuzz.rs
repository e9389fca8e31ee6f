//! Config values fuzzed through the binary: every numeric key of the schema, set to 0, −1 and a
//! huge value on a tiny run of the model it belongs to, gives an error or a run, never a panic,
//! an abort or a hang.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nerf_core::config::RunConfig;

/// The smallest runs of each model: a few steps on a 12-pixel procedural scene or image.
fn base(key: &str) -> Vec<&'static str> {
    let scene = ["data.kind=\"procedural\"", "data.image_size=12", "data.views=3", "data.val_views=1"];
    let mut sets: Vec<&'static str> = vec!["train.steps=2", "train.max_seconds=3", "eval.every=0", "eval.val_images=1"];
    if key.starts_with("model.encoding") || key == "model.width" || key == "model.depth" || key == "model.activation" {
        sets.extend(["data.image_size=12", "model.width=8", "model.depth=1"]);
        return sets;
    }
    sets.extend(scene);
    if key.starts_with("model.ngp") || key.starts_with("model.nerfw") {
        sets.extend([
            "model.kind=\"ngp\"",
            "model.ngp.max_log2_table=12",
            "model.ngp.sample_budget=2048",
            "model.nerfw.appearance_dim=2",
            "model.nerfw.transient_dim=2",
            "train.batch_size=64",
        ]);
    } else if key.starts_with("model.mpi") {
        sets.extend(["model.kind=\"mpi\"", "model.mpi.planes=4", "train.batch_size=64"]);
    } else {
        sets.extend([
            "model.kind=\"nerf\"",
            "model.nerf.width=8",
            "model.nerf.depth=1",
            "model.nerf.skips=[]",
            "model.nerf.coarse_samples=4",
            "model.nerf.fine_samples=2",
            "train.batch_size=32",
        ]);
    }
    sets
}

fn numeric_keys(t: &toml::Table, prefix: &str, out: &mut Vec<(String, bool)>) {
    for (k, v) in t {
        let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(sub) => numeric_keys(sub, &p, out),
            toml::Value::Integer(_) => out.push((p, false)),
            toml::Value::Float(_) => out.push((p, true)),
            // "auto" sizes take numbers too.
            toml::Value::String(s) if s == "auto" => out.push((p, true)),
            _ => {}
        }
    }
}

/// The line of a failed run's stderr that says what went wrong: the panic's message (the line
/// after "panicked at"), an allocation failure, or else the last line.
fn telling_line(stderr: &str) -> String {
    let lines: Vec<&str> = stderr.lines().collect();
    if let Some(i) = lines.iter().position(|l| l.contains("panicked at")) {
        return format!("{} {}", lines[i], lines.get(i + 1).unwrap_or(&""));
    }
    let alloc = lines.iter().find(|l| l.contains("memory allocation"));
    alloc.or(lines.last()).unwrap_or(&"").to_string()
}

#[test]
fn every_numeric_key_at_its_extremes_gives_an_error_or_a_run() {
    let mut keys = Vec::new();
    numeric_keys(&toml::Table::try_from(RunConfig::default()).expect("schema"), "", &mut keys);
    assert!(keys.len() > 60, "only {} numeric keys", keys.len());
    let dir = common::scratch("fuzz", "runs");
    let mut cases = Vec::new();
    for (key, float) in &keys {
        let mut values = vec!["0".to_owned(), "-1".to_owned(), "1099511627776".to_owned()];
        if *float {
            values.extend(["1e30".to_owned(), "nan".to_owned()]);
        }
        for v in values {
            cases.push((key.clone(), v));
        }
    }
    let mut failures = Vec::new();
    let started = Instant::now();
    // Two at a time: the machines this runs on have two cores.
    for pair in cases.chunks(2) {
        let children: Vec<_> = pair
            .iter()
            .enumerate()
            .map(|(i, (key, value))| {
                let out = dir.join(format!("run-{i}"));
                let _ = std::fs::remove_dir_all(&out);
                let mut cmd = Command::new(env!("CARGO_BIN_EXE_nerf-cli"));
                cmd.current_dir(env!("CARGO_MANIFEST_DIR"))
                    .args(["fit", "--config", "../configs/image-base.toml", "--quiet", "--max-memory", "4GiB", "--out"])
                    .arg(&out)
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped());
                for set in base(key) {
                    cmd.args(["--set", set]);
                }
                cmd.args(["--set", &format!("{key}={value}")]);
                (key, value, cmd.spawn().expect("spawn"))
            })
            .collect();
        for (key, value, mut child) in children {
            let deadline = Instant::now() + Duration::from_secs(120);
            let status = loop {
                if let Some(status) = child.try_wait().expect("wait") {
                    break Some(status);
                }
                if Instant::now() > deadline {
                    let _ = child.kill();
                    break None;
                }
                std::thread::sleep(Duration::from_millis(20));
            };
            let mut stderr = String::new();
            if let Some(mut e) = child.stderr.take() {
                use std::io::Read;
                let _ = e.read_to_string(&mut stderr);
            }
            let verdict = match status.and_then(|s| s.code()) {
                None => Some("hung or was killed by a signal".to_owned()),
                Some(0) => None,
                Some(1) if stderr.contains("error: ") && !stderr.contains("panicked") => None,
                Some(code) => Some(format!("exit {code}")),
            };
            if let Some(why) = verdict {
                failures.push(format!("{key}={value}: {why}: {}", telling_line(&stderr)));
            }
        }
    }
    eprintln!("{} cases in {:.0} s", cases.len(), started.elapsed().as_secs_f64());
    std::fs::remove_dir_all(&dir).ok();
    assert!(failures.is_empty(), "{} of {} cases failed:\n{}", failures.len(), cases.len(), failures.join("\n"));
}
