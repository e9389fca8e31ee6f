//! Runs COLMAP's (and ffmpeg's) command-line programs: headless (`QT_QPA_PLATFORM=offscreen`),
//! every line they print appended to the capture's log under a header naming the stage and
//! the command, the lines that tell progress parsed as they come ([`StageProgress`]), and a
//! deadline after which the program is killed. A program that is not installed, exits with an
//! error or dies from a signal is an error naming the stage, the exit and the log.

use std::ffi::{OsStr, OsString};
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

/// How to install COLMAP, in the one line a machine without it gets.
pub const COLMAP_INSTALL: &str = "COLMAP is not installed (no `colmap` on PATH): install it with \
     `apt-get install colmap` (Debian, Ubuntu), `brew install colmap` (macOS) or from \
     https://colmap.github.io/install.html, or pass --colmap PATH";
/// The same for ffmpeg.
pub const FFMPEG_INSTALL: &str = "ffmpeg is not installed (no `ffmpeg` on PATH): install it with \
     `apt-get install ffmpeg` (Debian, Ubuntu) or `brew install ffmpeg` (macOS), or pass --ffmpeg PATH";

/// A progress line of COLMAP's, parsed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageProgress {
    /// `Processed file [i/n]` (feature extraction).
    Files(usize, usize),
    /// `Matching block [i/n, j/m]` (exhaustive) or `Matching image [i/n]` (sequential): done, total.
    Blocks(usize, usize),
    /// `Loading matches... k` (the mapper: image pairs with verified matches).
    Pairs(usize),
    /// `Registering image #id (k)`: the `k`-th image registered in the current model.
    Registered(usize),
}

fn bracket(s: &str) -> Option<Vec<usize>> {
    let inner = s.split('[').nth(1)?.split(']').next()?;
    inner.split(['/', ',']).map(|p| p.trim().parse().ok()).collect()
}

/// Parses one line of COLMAP's output (see [`StageProgress`]).
pub fn parse_progress(line: &str) -> Option<StageProgress> {
    let line = line.trim();
    if line.starts_with("Processed file [") {
        let v = bracket(line)?;
        return (v.len() == 2).then(|| StageProgress::Files(v[0], v[1]));
    }
    if line.starts_with("Matching block [") {
        // [i/n, j/m]: block (i, j) of n × m.
        let v = bracket(line)?;
        return (v.len() == 4).then(|| StageProgress::Blocks((v[0] - 1).saturating_mul(v[3]) + v[2], v[1] * v[3]));
    }
    if line.starts_with("Matching image [") {
        let v = bracket(line)?;
        return (v.len() == 2).then(|| StageProgress::Blocks(v[0], v[1]));
    }
    if let Some(rest) = line.strip_prefix("Loading matches...") {
        return rest.split_whitespace().next()?.parse().ok().map(StageProgress::Pairs);
    }
    if line.starts_with("Registering image #") {
        let k = line.rsplit('(').next()?.trim_end_matches(')').trim().parse().ok()?;
        return Some(StageProgress::Registered(k));
    }
    None
}

/// A program run under one log and one deadline.
#[derive(Debug)]
pub struct Colmap {
    program: PathBuf,
    log: File,
    log_path: PathBuf,
    deadline: Option<Instant>,
}

impl Colmap {
    /// COLMAP at `program`, logging to `log_path` (appended), stopping at `deadline`.
    pub fn new(program: &Path, log_path: &Path, deadline: Option<Instant>) -> Result<Self> {
        let log = File::options()
            .create(true)
            .append(true)
            .open(log_path)
            .with_context(|| format!("opening {}", log_path.display()))?;
        Ok(Self { program: program.to_path_buf(), log, log_path: log_path.to_path_buf(), deadline })
    }

    /// Runs COLMAP's `args` (the first is its command) as stage `stage`, passing each
    /// progress line to `on_progress`.
    pub fn run(&mut self, stage: &str, args: &[OsString], on_progress: &mut dyn FnMut(StageProgress)) -> Result<()> {
        let mut sink = |line: &str| {
            if let Some(p) = parse_progress(line) {
                on_progress(p);
            }
        };
        run_logged(
            &Tool { name: "COLMAP", program: &self.program, install: COLMAP_INSTALL },
            stage,
            args,
            &mut self.log,
            &self.log_path,
            self.deadline,
            &mut sink,
        )
    }
}

/// A program `run_logged` runs, and the line that says how to install it.
#[derive(Debug, Clone, Copy)]
pub struct Tool<'a> {
    pub name: &'a str,
    pub program: &'a Path,
    pub install: &'a str,
}

/// Runs `tool` with `args`, appending its output to `log` and passing each line to `on_line`;
/// kills it at `deadline` (see the module doc).
pub fn run_logged(
    tool: &Tool<'_>,
    stage: &str,
    args: &[OsString],
    log: &mut File,
    log_path: &Path,
    deadline: Option<Instant>,
    on_line: &mut dyn FnMut(&str),
) -> Result<()> {
    let shown: Vec<String> = args.iter().map(|a| a.to_string_lossy().into_owned()).collect();
    writeln!(log, "\n==== {stage}: {} {}", tool.program.display(), shown.join(" "))
        .with_context(|| format!("writing {}", log_path.display()))?;
    if deadline.is_some_and(|d| Instant::now() >= d) {
        bail!("--timeout reached before {stage}");
    }
    let mut child = match Command::new(tool.program)
        .args(args)
        .env("QT_QPA_PLATFORM", "offscreen")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
    {
        Ok(c) => c,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => bail!("{}", tool.install),
        Err(e) => return Err(e).with_context(|| format!("starting {}", tool.program.display())),
    };
    let (tx, rx) = mpsc::channel::<String>();
    let readers: Vec<_> = [
        child.stdout.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
        child.stderr.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
    ]
    .into_iter()
    .flatten()
    .map(|stream| {
        let tx = tx.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stream).split(b'\n').map_while(Result::ok) {
                let line = String::from_utf8_lossy(&line).trim_end_matches('\r').to_string();
                if tx.send(line).is_err() {
                    break;
                }
            }
        })
    })
    .collect();
    drop(tx);
    let mut last_lines: Vec<String> = Vec::new();
    let mut timed_out = false;
    loop {
        let wait = deadline.map_or(Duration::from_millis(500), |d| {
            d.saturating_duration_since(Instant::now()).min(Duration::from_millis(500))
        });
        match rx.recv_timeout(wait) {
            Ok(line) => {
                let _ = writeln!(log, "{line}");
                on_line(&line);
                last_lines.push(line);
                if last_lines.len() > 4 {
                    last_lines.remove(0);
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if deadline.is_some_and(|d| Instant::now() >= d) {
                    timed_out = true;
                    let _ = child.kill();
                    break;
                }
            }
        }
    }
    let status = child.wait().with_context(|| format!("waiting for {}", tool.program.display()))?;
    // After a kill, a reader may wait on a pipe a grandchild still holds: it is left to end.
    if !timed_out {
        for r in readers {
            let _ = r.join();
        }
    }
    let _ = log.flush();
    if timed_out {
        let _ = writeln!(log, "==== {stage}: stopped by --timeout");
        bail!("{} {stage} ran past --timeout and was stopped", tool.name);
    }
    if !status.success() {
        let how = match (status.code(), signal_of(&status)) {
            (Some(code), _) => format!("exited with status {code}"),
            (None, Some(sig)) => format!("crashed (signal {sig})"),
            (None, None) => "failed".to_string(),
        };
        let tail = last_lines.iter().filter(|l| !l.trim().is_empty()).cloned().collect::<Vec<_>>().join(" | ");
        let _ = writeln!(log, "==== {stage}: {how}");
        bail!("{} {stage} {how}{}", tool.name, if tail.is_empty() { String::new() } else { format!(": {tail}") });
    }
    Ok(())
}

#[cfg(unix)]
fn signal_of(status: &std::process::ExitStatus) -> Option<i32> {
    std::os::unix::process::ExitStatusExt::signal(status)
}

#[cfg(not(unix))]
fn signal_of(_: &std::process::ExitStatus) -> Option<i32> {
    None
}

fn os(args: &[&dyn AsRef<OsStr>]) -> Vec<OsString> {
    args.iter().map(|a| a.as_ref().to_os_string()).collect()
}

/// `feature_extractor`'s arguments: CPU SIFT, `model`, one camera for all images when `shared`.
pub fn feature_args(db: &Path, images: &Path, model: &str, shared: bool) -> Vec<OsString> {
    os(&[
        &"feature_extractor",
        &"--database_path",
        &db,
        &"--image_path",
        &images,
        &"--ImageReader.camera_model",
        &model,
        &"--ImageReader.single_camera",
        &if shared { "1" } else { "0" },
        &"--SiftExtraction.use_gpu",
        &"0",
    ])
}

/// The matcher's arguments: every pair (`exhaustive`) or neighbours in name order.
pub fn matcher_args(db: &Path, exhaustive: bool) -> Vec<OsString> {
    let command = if exhaustive { "exhaustive_matcher" } else { "sequential_matcher" };
    os(&[&command, &"--database_path", &db, &"--SiftMatching.use_gpu", &"0"])
}

/// The mapper's arguments: models written to `sparse/0`, `sparse/1`, ….
pub fn mapper_args(db: &Path, images: &Path, sparse: &Path) -> Vec<OsString> {
    os(&[&"mapper", &"--database_path", &db, &"--image_path", &images, &"--output_path", &sparse])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colmap_progress_lines_parse() {
        assert_eq!(parse_progress("Processed file [3/20]"), Some(StageProgress::Files(3, 20)));
        assert_eq!(parse_progress("Matching block [1/1, 1/1] in 15.031s"), Some(StageProgress::Blocks(1, 1)));
        assert_eq!(parse_progress("Matching block [2/3, 1/3] in 1s"), Some(StageProgress::Blocks(4, 9)));
        assert_eq!(parse_progress("Matching image [7/40] in 0.5s"), Some(StageProgress::Blocks(7, 40)));
        assert_eq!(parse_progress("Loading matches... 190 in 0.002s"), Some(StageProgress::Pairs(190)));
        assert_eq!(parse_progress("Registering image #13 (4)"), Some(StageProgress::Registered(4)));
        assert_eq!(parse_progress("Processed file [x/20]"), None);
        assert_eq!(parse_progress("Elapsed time: 0.068 [minutes]"), None);
    }
}
