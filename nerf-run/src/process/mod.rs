//! `nerf-cli process`: from a folder of photos or a video to a capture that
//! `configs/colmap-ngp.toml` fits unchanged, by driving the real COLMAP (and ffmpeg for a
//! video), as nerfstudio's `ns-process-data` does.
//!
//! Stages, each reported with its counts and time ([`ProcessEvent`]):
//! 1. **inputs** ([`inputs`]): the photos are checked (PNG or JPEG, one size under a shared
//!    camera, names a file may have) and copied; a video's frames are chosen by ffmpeg and
//!    sharpness ([`video`]).
//! 2. **features**: `colmap feature_extractor`, CPU SIFT, one shared camera or one per image,
//!    the camera model a flag. The CLI's default is `SIMPLE_RADIAL` (focal, centre, one radial
//!    term: COLMAP's own default), not ns-process-data's `OPENCV`: on fern's 20 phone photos
//!    it mapped in 3 s instead of 20 s and agreed better with the poses COLMAP gives the
//!    full-size photos (median 0.34° against 0.58°; docs/capture.md). Every model the loader
//!    undistorts may be chosen.
//! 3. **matching**: `exhaustive_matcher` for photos (up to [`EXHAUSTIVE_LIMIT`]), and
//!    `sequential_matcher` for video frames or larger sets.
//! 4. **mapping**: `colmap mapper`. When it makes several models the one with the most
//!    registered images becomes `sparse/0` and the others are reported and removed
//!    ([`models`]); the images no model registered are named.
//! 5. **check**: the capture is loaded as `data.kind = "colmap"` would load it.
//!
//! The capture is written to a hidden folder beside `--out` and moved into place only when
//! every stage succeeded ([`capture_dir`]), so a failed or interrupted run leaves no
//! half-written capture; COLMAP's log (`colmap.log`) is kept beside `--out` then.
//! `CAPTURE/process.json` records what was run and found ([`ProcessReport`]).

pub mod capture_dir;
pub mod colmap_runner;
pub mod inputs;
pub mod models;
pub mod video;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::process::capture_dir::StagedCapture;
use crate::process::colmap_runner::{Colmap, StageProgress};

/// Photos up to which `--matcher auto` matches every pair (COLMAP's guidance for exhaustive
/// matching: up to a few hundred images); beyond, and for video frames, sequential matching.
pub const EXHAUSTIVE_LIMIT: usize = 300;

/// Where the photos come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    Images(PathBuf),
    /// A video and the number of frames to keep.
    Video {
        path: PathBuf,
        frames: usize,
    },
}

/// One COLMAP camera for every image, or one per image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraSharing {
    Single,
    PerImage,
}

/// Which pairs COLMAP matches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Matcher {
    /// Exhaustive for up to [`EXHAUSTIVE_LIMIT`] photos, sequential for more and for video.
    Auto,
    Exhaustive,
    Sequential,
}

/// Parses the flag spellings (`single`, `per-image`; `auto`, `exhaustive`, `sequential`): the
/// serde names, listed in the error.
macro_rules! from_flag {
    ($($t:ty: $names:literal),+) => {$(
        impl std::str::FromStr for $t {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                nerf_data::names::config_value(s).ok_or_else(|| format!("{s:?} is not one of {}", $names))
            }
        }
    )+};
}
from_flag!(CameraSharing: "single, per-image", Matcher: "auto, exhaustive, sequential");

/// `--timeout SECONDS` as a duration: more than 0, at most 10⁷.
pub fn timeout_from_seconds(seconds: Option<f64>) -> Result<Option<Duration>> {
    match seconds {
        Some(s) if !(s.is_finite() && s > 0.0 && s <= 1e7) => bail!("--timeout {s}: seconds, from 0 to 10^7"),
        s => Ok(s.map(Duration::from_secs_f64)),
    }
}

impl ProcessEvent {
    /// The event as the CLI prints it on stderr, and whether it ends its line (progress
    /// rewrites one line in place).
    pub fn line(&self) -> (String, bool) {
        match self {
            Self::Stage { stage, detail } => (format!("{stage}: {detail}"), true),
            Self::Progress { stage, done, total: Some(t), what } => (format!("\r  {stage}: {done}/{t} {what}"), false),
            Self::Progress { stage, done, total: None, what } => (format!("\r  {stage}: {done} {what}"), false),
            Self::Done { stage, seconds, summary } => (format!("\r  {stage} done in {seconds:.1} s: {summary}"), true),
            Self::Note(note) => (format!("  note: {note}"), true),
        }
    }
}

/// What `process` is asked to do.
#[derive(Debug, Clone)]
pub struct ProcessOptions {
    pub source: Source,
    /// The capture folder to create (it must not exist).
    pub out: PathBuf,
    /// COLMAP's camera model name (`OPENCV`, `SIMPLE_RADIAL`, `PINHOLE`, …: the ones the loader reads).
    pub camera_model: String,
    pub camera: CameraSharing,
    pub matcher: Matcher,
    /// Also write `images_F` copies downscaled by each factor (area filter).
    pub downscales: Vec<usize>,
    /// Give up (and stop COLMAP or ffmpeg) after this long in all.
    pub timeout: Option<Duration>,
    /// The `colmap` and `ffmpeg` programs (found on `PATH` by default).
    pub colmap: PathBuf,
    pub ffmpeg: PathBuf,
}

/// Progress of a processing run, for the CLI to print.
#[derive(Debug, Clone, PartialEq)]
pub enum ProcessEvent {
    /// A stage starts.
    Stage { stage: &'static str, detail: String },
    /// A stage's progress (`done` of `total`, when known).
    Progress { stage: &'static str, done: usize, total: Option<usize>, what: &'static str },
    /// A stage ended after `seconds`, with what it found.
    Done { stage: &'static str, seconds: f64, summary: String },
    /// Something the user should know that does not stop the run.
    Note(String),
}

/// One stage's time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageTime {
    pub stage: String,
    pub seconds: f64,
}

/// What a processing run did and found (`CAPTURE/process.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport {
    /// `images` or `video`, and the source path.
    pub source: String,
    pub source_path: String,
    pub camera_model: String,
    pub camera: CameraSharing,
    /// The matcher that ran (`exhaustive` or `sequential`).
    pub matcher: Matcher,
    /// Images given to COLMAP (video: frames kept).
    pub images: usize,
    /// Image pairs with verified matches (COLMAP's mapper count).
    pub matched_pairs: Option<usize>,
    /// Images in the kept model (`sparse/0`).
    pub registered: usize,
    /// Images no kept model holds, by name.
    pub unregistered: Vec<String>,
    /// Registered images of each other model COLMAP made (removed).
    pub other_models: Vec<usize>,
    /// Sparse points of the kept model.
    pub points: usize,
    /// The `images_F` folders written.
    pub downscales: Vec<usize>,
    pub stages: Vec<StageTime>,
    /// Wall time of the whole run.
    pub seconds: f64,
}

/// Runs every stage (see the module doc); returns the report written to `process.json`.
pub fn process(options: &ProcessOptions, on_event: &mut dyn FnMut(ProcessEvent)) -> Result<ProcessReport> {
    check_options(options)?;
    let start = Instant::now();
    let deadline = options.timeout.map(|t| start + t);
    let staged = StagedCapture::create(&options.out)?;
    let result = run_stages(options, &staged, deadline, start, on_event);
    match result {
        Ok(report) => {
            staged.finish().with_context(|| format!("moving the finished capture to {}", options.out.display()))?;
            Ok(report)
        }
        Err(e) => match staged.abandon() {
            Some(log) => Err(anyhow::anyhow!("{e:#} (the log is kept in {})", log.display())),
            None => Err(e),
        },
    }
}

fn check_options(options: &ProcessOptions) -> Result<()> {
    const READ: &str = "OPENCV, SIMPLE_RADIAL, RADIAL, PINHOLE or SIMPLE_PINHOLE";
    match nerf_data::formats::colmap::model::CameraModel::from_name(&options.camera_model) {
        Some(m) if m.is_supported() => {}
        Some(m) => bail!("--camera-model {}: the loader cannot undistort it (use {READ})", m.name),
        None => bail!("--camera-model {:?} is not a COLMAP camera model ({READ})", options.camera_model),
    }
    for &f in &options.downscales {
        if !(2..=64).contains(&f) {
            bail!("--downscale {f}: a factor from 2 to 64");
        }
    }
    if let Source::Video { frames, .. } = options.source
        && !(2..=inputs::MAX_IMAGES).contains(&frames)
    {
        bail!("--frames {frames}: from 2 to {}", inputs::MAX_IMAGES);
    }
    Ok(())
}

fn timed<T>(
    stage: &'static str,
    detail: String,
    stages: &mut Vec<StageTime>,
    on_event: &mut dyn FnMut(ProcessEvent),
    run: impl FnOnce(&mut dyn FnMut(ProcessEvent)) -> Result<(T, String)>,
) -> Result<T> {
    on_event(ProcessEvent::Stage { stage, detail });
    let t = Instant::now();
    let (value, summary) = run(on_event)?;
    let seconds = t.elapsed().as_secs_f64();
    stages.push(StageTime { stage: stage.into(), seconds });
    on_event(ProcessEvent::Done { stage, seconds, summary });
    Ok(value)
}

fn run_stages(
    options: &ProcessOptions,
    staged: &StagedCapture,
    deadline: Option<Instant>,
    start: Instant,
    on_event: &mut dyn FnMut(ProcessEvent),
) -> Result<ProcessReport> {
    let root = staged.dir();
    let images_dir = root.join("images");
    let mut stages = Vec::new();
    let shared = options.camera == CameraSharing::Single;
    let (names, source, source_path, video) = match &options.source {
        Source::Images(dir) => {
            let names = timed("inputs", format!("photos in {}", dir.display()), &mut stages, on_event, |ev| {
                let found = inputs::collect_images(dir, shared)?;
                for skipped in &found.skipped {
                    ev(ProcessEvent::Note(format!("skipped {skipped}: not a PNG or JPEG file")));
                }
                inputs::copy_images(&found.images, &images_dir)?;
                let (w, h) = (found.images[0].width, found.images[0].height);
                let summary = format!("{} photos, {w}×{h} (first)", found.images.len());
                Ok((found.images.into_iter().map(|i| i.name).collect::<Vec<_>>(), summary))
            })?;
            (names, "images", dir, false)
        }
        Source::Video { path, frames } => {
            let names =
                timed("frames", format!("{frames} frames of {}", path.display()), &mut stages, on_event, |ev| {
                    let picked = video::extract_frames(&options.ffmpeg, path, *frames, &images_dir, deadline, ev)?;
                    let summary = format!(
                        "{} frames kept of {} decoded ({} candidates scored by sharpness)",
                        picked.names.len(),
                        picked.total_frames,
                        picked.candidates
                    );
                    Ok((picked.names, summary))
                })?;
            (names, "video", path, true)
        }
    };
    let matcher = match options.matcher {
        Matcher::Auto if video || names.len() > EXHAUSTIVE_LIMIT => Matcher::Sequential,
        Matcher::Auto => Matcher::Exhaustive,
        m => m,
    };
    let mut colmap = Colmap::new(&options.colmap, &staged.log_path(), deadline)?;
    let db = root.join("database.db");
    let n = names.len();
    timed(
        "features",
        format!("SIFT on the CPU, {} {}", options.camera_model, camera_words(shared)),
        &mut stages,
        on_event,
        |ev| {
            let args = colmap_runner::feature_args(&db, &images_dir, &options.camera_model, shared);
            colmap.run("features", &args, &mut |p| progress(ev, "features", p, n))?;
            Ok(((), format!("{n} images")))
        },
    )?;
    let matcher_name = if matcher == Matcher::Exhaustive { "exhaustive" } else { "sequential" };
    timed("matching", format!("{matcher_name} matching"), &mut stages, on_event, |ev| {
        let args = colmap_runner::matcher_args(&db, matcher == Matcher::Exhaustive);
        colmap.run("matching", &args, &mut |p| progress(ev, "matching", p, n))?;
        Ok(((), matcher_name.to_string()))
    })?;
    let sparse = root.join("sparse");
    std::fs::create_dir_all(&sparse).with_context(|| format!("creating {}", sparse.display()))?;
    let mut pairs = None;
    let kept = timed("mapping", "incremental mapping".into(), &mut stages, on_event, |ev| {
        let args = colmap_runner::mapper_args(&db, &images_dir, &sparse);
        let ran = colmap.run("mapping", &args, &mut |p| {
            if let StageProgress::Pairs(k) = p {
                pairs = Some(k);
            }
            progress(ev, "mapping", p, n)
        });
        // A mapper that made no model exits with an error: say what that means first.
        let kept = match (ran, models::keep_largest(&sparse, &names, pairs)) {
            (Ok(()), kept) => kept?,
            (Err(e), Err(none)) => bail!("{none:#} ({e:#})"),
            (Err(e), Ok(_)) => return Err(e),
        };
        let mut summary = format!("{} of {n} images registered, {} points", kept.registered, kept.points);
        if let Some(p) = pairs {
            summary.push_str(&format!(", {p} image pairs matched"));
        }
        if !kept.other_models.is_empty() {
            summary.push_str(&format!(
                "; {} other model(s) of {:?} images removed",
                kept.other_models.len(),
                kept.other_models
            ));
        }
        Ok((kept, summary))
    })?;
    if !kept.unregistered.is_empty() {
        on_event(ProcessEvent::Note(format!(
            "{} image(s) not registered: {}",
            kept.unregistered.len(),
            preview(&kept.unregistered)
        )));
    }
    for &f in &options.downscales {
        timed("downscale", format!("images_{f}"), &mut stages, on_event, |_| {
            inputs::write_downscaled(&images_dir, &root.join(format!("images_{f}")), &names, f)?;
            Ok(((), format!("{n} images ÷{f}")))
        })?;
    }
    timed("check", "loading the capture as data.kind = \"colmap\"".into(), &mut stages, on_event, |_| {
        let frames = models::check_loads(root)?;
        Ok(((), format!("{frames} frames load")))
    })?;
    let report = ProcessReport {
        source: source.into(),
        source_path: source_path.display().to_string(),
        camera_model: options.camera_model.clone(),
        camera: options.camera,
        matcher,
        images: n,
        matched_pairs: pairs,
        registered: kept.registered,
        unregistered: kept.unregistered,
        other_models: kept.other_models,
        points: kept.points,
        downscales: options.downscales.clone(),
        stages,
        seconds: start.elapsed().as_secs_f64(),
    };
    let json = serde_json::to_string_pretty(&report).context("serialising the report")?;
    nerf_data::atomic_write(&root.join("process.json"), json.as_bytes())?;
    Ok(report)
}

fn camera_words(shared: bool) -> &'static str {
    if shared { "camera shared by all images" } else { "camera per image" }
}

fn progress(on_event: &mut dyn FnMut(ProcessEvent), stage: &'static str, p: StageProgress, images: usize) {
    let event = match p {
        StageProgress::Files(done, total) => ProcessEvent::Progress { stage, done, total: Some(total), what: "images" },
        StageProgress::Blocks(done, total) => {
            ProcessEvent::Progress { stage, done, total: Some(total), what: "blocks" }
        }
        StageProgress::Registered(k) => {
            ProcessEvent::Progress { stage, done: k, total: Some(images), what: "registered" }
        }
        StageProgress::Pairs(k) => ProcessEvent::Progress { stage, done: k, total: None, what: "image pairs matched" },
    };
    on_event(event);
}

/// The first few of `names`, and how many more.
pub fn preview(names: &[String]) -> String {
    const SHOWN: usize = 8;
    let mut s = names.iter().take(SHOWN).cloned().collect::<Vec<_>>().join(", ");
    if names.len() > SHOWN {
        s.push_str(&format!(" and {} more", names.len() - SHOWN));
    }
    s
}
