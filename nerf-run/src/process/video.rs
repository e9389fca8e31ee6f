//! A video's frames for COLMAP, chosen as ns-process-data and instant-ngp's `colmap2nerf`
//! do (spread evenly over the video) and then by sharpness: ffmpeg counts the video's frames,
//! decodes up to [`OVERSAMPLE`]× as many evenly spaced candidates as frames are asked for, the
//! candidates are cut into that many consecutive runs, and each run keeps its sharpest frame
//! (the variance of the Laplacian of its luma, the usual blur measure), so a motion-blurred
//! frame gives way to a sharp neighbour without leaving a gap in the orbit. Frames are named
//! `frame_00001.png`, … in time order (sequential matching pairs neighbours by name).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use nerf_data::ByteImage;

use crate::process::ProcessEvent;
use crate::process::capture_dir::LOG_FILE;
use crate::process::colmap_runner::{FFMPEG_INSTALL, Tool, run_logged};

/// Candidates decoded per frame kept.
pub const OVERSAMPLE: usize = 3;

/// The frames a video gave.
#[derive(Debug, Clone, PartialEq)]
pub struct PickedFrames {
    /// Names in `images/`, in time order.
    pub names: Vec<String>,
    /// Frames in the video.
    pub total_frames: usize,
    /// Candidates decoded and scored.
    pub candidates: usize,
}

/// The variance of the 4-neighbour Laplacian of `image`'s luma (0–255 scale), over its
/// interior pixels: 0 for a flat image, larger for sharper detail.
pub fn sharpness(image: &ByteImage) -> f64 {
    let (w, h, ch) = (image.width, image.height, image.channels);
    if w < 3 || h < 3 {
        return 0.0;
    }
    let luma: Vec<f64> = image
        .data
        .chunks_exact(ch)
        .map(|p| 0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2]))
        .collect();
    let (mut sum, mut sum2) = (0.0, 0.0);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            let l = luma[i - 1] + luma[i + 1] + luma[i - w] + luma[i + w] - 4.0 * luma[i];
            sum += l;
            sum2 += l * l;
        }
    }
    let n = ((w - 2) * (h - 2)) as f64;
    (sum2 / n - (sum / n).powi(2)).max(0.0)
}

/// The index of the sharpest candidate in each of `groups` consecutive runs of `scores`
/// (all of them when there are no more than `groups`).
pub fn pick_sharpest(scores: &[f64], groups: usize) -> Vec<usize> {
    let n = scores.len();
    if n <= groups {
        return (0..n).collect();
    }
    (0..groups)
        .map(|g| {
            let (a, b) = (g * n / groups, ((g + 1) * n / groups).max(g * n / groups + 1));
            (a..b).max_by(|&i, &j| scores[i].total_cmp(&scores[j]).then(j.cmp(&i))).unwrap_or(a)
        })
        .collect()
}

fn ffmpeg_tool(program: &Path) -> Tool<'_> {
    Tool { name: "ffmpeg", program, install: FFMPEG_INSTALL }
}

/// Extracts `frames` frames of `video` into `images` (see the module doc), logging ffmpeg's
/// output to the capture's log beside `images`.
pub fn extract_frames(
    ffmpeg: &Path,
    video: &Path,
    frames: usize,
    images: &Path,
    deadline: Option<Instant>,
    on_event: &mut dyn FnMut(ProcessEvent),
) -> Result<PickedFrames> {
    if !video.is_file() {
        bail!("--video {}: no such file", video.display());
    }
    let root = images.parent().context("the images folder has a parent")?;
    let log_path = root.join(LOG_FILE);
    let mut log = std::fs::File::options().create(true).append(true).open(&log_path)?;
    let tool = ffmpeg_tool(ffmpeg);
    let input = |v: &Path| -> Vec<std::ffi::OsString> {
        ["-nostdin", "-v", "error", "-i"].iter().map(Into::into).chain([v.as_os_str().to_os_string()]).collect()
    };
    // 1. Count the frames (packets of the first video stream, without decoding).
    let mut args = input(video);
    args.extend(["-map", "0:v:0", "-c", "copy", "-f", "null", "-progress", "pipe:1", "-"].map(Into::into));
    let mut total = 0usize;
    run_logged(&tool, "frames (count)", &args, &mut log, &log_path, deadline, &mut |line| {
        if let Some(v) = line.strip_prefix("frame=").and_then(|v| v.trim().parse().ok()) {
            total = v;
        }
    })
    .with_context(|| format!("reading the video {}", video.display()))?;
    if total < 2 {
        bail!("{}: ffmpeg found {total} video frame(s); a capture needs at least 2", video.display());
    }
    // 2. Decode evenly spaced candidates.
    let wanted = frames.saturating_mul(OVERSAMPLE).min(total);
    let every = (total / wanted).max(1);
    let candidates_dir = root.join("candidates");
    std::fs::create_dir_all(&candidates_dir)?;
    let mut args = input(video);
    args.extend([
        "-map".into(),
        "0:v:0".into(),
        "-vf".into(),
        format!("select=not(mod(n\\,{every}))").into(),
        "-fps_mode".into(),
        "vfr".into(),
        "-frames:v".into(),
        wanted.to_string().into(),
        "-progress".into(),
        "pipe:1".into(),
        candidates_dir.join("c_%06d.png").into_os_string(),
    ]);
    run_logged(&tool, "frames (decode)", &args, &mut log, &log_path, deadline, &mut |line| {
        if let Some(done) = line.strip_prefix("frame=").and_then(|v| v.trim().parse().ok()) {
            on_event(ProcessEvent::Progress { stage: "frames", done, total: Some(wanted), what: "decoded" });
        }
    })
    .with_context(|| format!("decoding the video {}", video.display()))?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(&candidates_dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    files.sort();
    if files.len() < 2 {
        bail!("{}: ffmpeg decoded {} frame(s); a capture needs at least 2", video.display(), files.len());
    }
    // 3. Keep the sharpest of each run.
    let mut scores = Vec::with_capacity(files.len());
    for f in &files {
        scores.push(sharpness(&ByteImage::load(f)?));
    }
    std::fs::create_dir_all(images)?;
    let mut names = Vec::new();
    for (k, i) in pick_sharpest(&scores, frames).into_iter().enumerate() {
        let name = format!("frame_{:05}.png", k + 1);
        std::fs::rename(&files[i], images.join(&name))?;
        names.push(name);
    }
    std::fs::remove_dir_all(&candidates_dir)?;
    Ok(PickedFrames { names, total_frames: total, candidates: files.len() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sharpest_frame_of_each_run_is_kept() {
        // Closed form: a checkerboard's 4-neighbour Laplacian is ±4·255·… — any detail beats a
        // flat image, whose variance is exactly 0.
        let flat = ByteImage { width: 4, height: 4, channels: 3, data: vec![100; 48] };
        assert_eq!(sharpness(&flat), 0.0);
        let data: Vec<u8> = (0..16).flat_map(|i| [if (i / 4 + i % 4) % 2 == 0 { 0 } else { 255 }; 3]).collect();
        let checker = ByteImage { width: 4, height: 4, channels: 3, data };
        // Interior 2×2 pixels: Laplacian of a luma-255 pixel among 0s is −4·255 (and +4·255 for
        // a 0 among 255s): mean 0, variance (4·255)² — luma weights sum to 1 (to within 1e-9).
        assert!((sharpness(&checker) - (4.0f64 * 255.0).powi(2)).abs() < 1e-3, "{}", sharpness(&checker));
        assert_eq!(pick_sharpest(&[1.0, 5.0, 2.0, 0.0, 0.5, 3.0], 2), [1, 5]);
        assert_eq!(pick_sharpest(&[1.0, 1.0, 1.0], 2), [0, 1], "ties keep the earlier frame");
        assert_eq!(pick_sharpest(&[1.0, 2.0], 5), [0, 1]);
    }
}
