//! `nerf-cli render --run RUN_DIR [--path orbit|spiral|split:NAME|FILE.json] [--out DIR]
//! [--frames N]`: RGB, depth and opacity PNGs per camera and an animated GIF of the RGB frames
//! (and `video.mp4` when `ffmpeg` is on the PATH).
//!
//! Paths: `orbit` circles the scene-box centre at the training cameras' mean distance and
//! elevation, "up" being their mean up vector; `spiral` is the LLFF path of the NeRF code
//! (two turns around the recentred average camera, radii = the 90th percentile of the camera
//! offsets, looking at the focus depth `1 / (0.25/close + 0.75/inf)`); `split:NAME` renders the
//! cameras of a split; `FILE.json` is a camera path in nerfstudio's format (as the viewer saves
//! it: [`nerf_run::view::camera_path`]), rendered at its own size and frame rate. Depth images map
//! `[near, far]` to white … black. NeRF-W models render
//! `split:train` with each image's own latents and transient field (also written alone as
//! `static_*.png` and `transient_*.png`), every other camera with the mean appearance.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};
use nerf_core::eval::render_batch;
use nerf_core::models::nerfw::Appearance;
use nerf_data::vector::{cross, dot, normalize};
use nerf_data::{Camera, SceneSplit, Split, camera_rays, load_split, look_at};
use nerf_run::run::open::scene_run_config;
use nerf_run::run::scene_checkpoint::load_scene_model;
use nerf_run::view::camera_path::CameraPath;
use nerf_run::view::png::grey_map;

use crate::backend;

/// The most cameras `--frames` may ask for (an hour of video at 25 frames a second, ten times
/// over): the count is bounded before the cameras are made.
pub const MAX_FRAMES: usize = 1_000_000;

/// Arguments of `render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// The run directory (config.toml + checkpoint).
    #[arg(long, value_name = "RUN_DIR")]
    pub run: PathBuf,
    /// `orbit`, `spiral` (forward-facing scenes), `split:NAME` or a camera path FILE.json
    /// (nerfstudio's format, as `nerf-cli view` saves it).
    #[arg(long, default_value = "orbit")]
    pub path: String,
    /// Output folder (default: RUN_DIR/render-<path>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Cameras on orbit and spiral paths (default 24); with split:NAME, the first N cameras of
    /// the split (default: all). At least 1.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_FRAMES as u64))]
    pub frames: Option<usize>,
}

fn mean(v: impl Iterator<Item = [f32; 3]>) -> [f32; 3] {
    let (mut s, mut n) = ([0.0f32; 3], 0.0f32);
    for p in v {
        for k in 0..3 {
            s[k] += p[k];
        }
        n += 1.0;
    }
    s.map(|x| x / n.max(1.0))
}

fn orbit(train: &SceneSplit, count: usize) -> Vec<Camera> {
    let centre = train.scene_box.centre();
    let up = mean(train.frames.iter().map(|f| [f.camera.c2w[0][1], f.camera.c2w[1][1], f.camera.c2w[2][1]]));
    let n = dot(up, up).sqrt().max(1e-6);
    let up = up.map(|v| v / n);
    let offsets: Vec<[f32; 3]> = train
        .frames
        .iter()
        .map(|f| {
            let c = f.camera.centre();
            [c[0] - centre[0], c[1] - centre[1], c[2] - centre[2]]
        })
        .collect();
    let radius = offsets.iter().map(|o| dot(*o, *o).sqrt()).sum::<f32>() / offsets.len().max(1) as f32;
    let height = offsets.iter().map(|o| dot(*o, up)).sum::<f32>() / offsets.len().max(1) as f32;
    let ring = (radius * radius - height * height).max(1e-6).sqrt();
    // A basis of the plane orthogonal to `up`.
    let a = if up[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let e1 = normalize(cross(up, a));
    let e2 = cross(up, e1);
    let template = &train.frames[0].camera;
    (0..count)
        .map(|i| {
            let t = i as f32 / count as f32 * std::f32::consts::TAU;
            let eye = [0, 1, 2].map(|k| centre[k] + up[k] * height + ring * (t.cos() * e1[k] + t.sin() * e2[k]));
            Camera { c2w: look_at(eye, centre, up), distortion: None, ..template.clone() }
        })
        .collect()
}

fn spiral(train: &SceneSplit, count: usize) -> Result<Vec<Camera>> {
    let Some(ndc) = &train.ndc else {
        bail!("--path spiral is for forward-facing (NDC) scenes; use orbit");
    };
    let focus = ndc.focus_depth();
    let mut rads = [0.0f32; 3];
    for (k, r) in rads.iter_mut().enumerate() {
        let mut v: Vec<f32> = train.frames.iter().map(|f| f.camera.centre()[k].abs()).collect();
        v.sort_by(f32::total_cmp);
        *r = v[((v.len() as f32 * 0.9) as usize).min(v.len() - 1)];
    }
    let template = &train.frames[0].camera;
    Ok((0..count)
        .map(|i| {
            let t = i as f32 / count as f32 * 2.0 * std::f32::consts::TAU;
            let eye = [t.cos() * rads[0], -t.sin() * rads[1], -(0.5 * t).sin() * rads[2]];
            Camera { c2w: look_at(eye, [0.0, 0.0, -focus], [0.0, 1.0, 0.0]), ..template.clone() }
        })
        .collect())
}

pub(crate) fn render_command(args: &RenderArgs) -> Result<()> {
    let config = scene_run_config(&args.run, None, "render")?;
    let device = backend::usable_device(config.backend)?;
    let (model, _) = load_scene_model(&args.run, &device)?;
    let train = load_split(&config.data, Split::Train)?;
    let count = args.frames.unwrap_or(24);
    let camera_path = if args.path.ends_with(".json") {
        Some(CameraPath::load(std::path::Path::new(&args.path)).map_err(anyhow::Error::msg)?)
    } else {
        None
    };
    let other_split = match args.path.as_str() {
        _ if camera_path.is_some() => None,
        "orbit" | "spiral" => None,
        other => match other.strip_prefix("split:").and_then(nerf_data::names::config_value::<Split>) {
            Some(split) => Some(load_split(&config.data, split)?),
            None => {
                bail!("unknown --path {other}: expected orbit, spiral, split:train|val|test or a camera path FILE.json")
            }
        },
    };
    let (cameras, reference) = match (&other_split, args.path.as_str()) {
        (Some(s), _) => {
            let take = args.frames.unwrap_or(s.frames.len());
            (s.frames.iter().take(take).map(|f| f.camera.clone()).collect::<Vec<_>>(), s)
        }
        (None, _) if camera_path.is_some() => {
            (camera_path.as_ref().map(CameraPath::cameras).unwrap_or_default(), &train)
        }
        (None, "spiral") => (spiral(&train, count)?, &train),
        (None, _) => (orbit(&train, count), &train),
    };
    let label = match &camera_path {
        Some(_) => {
            std::path::Path::new(&args.path).file_stem().map_or("path".into(), |s| s.to_string_lossy().into_owned())
        }
        None => args.path.replace(':', "-"),
    };
    let out = args.out.clone().unwrap_or_else(|| args.run.join(format!("render-{label}")));
    let frame_ms = camera_path.as_ref().map_or(80.0, |p| 1000.0 / p.fps);
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let model = &model;
    let background = reference.background;
    let (near, far) = (reference.near, reference.far);
    // Training cameras render with their own image's latents (and NeRF-W's transient field,
    // saved apart as static_*.png and transient_*.png); novel cameras with the mean latent.
    let per_image = other_split.as_ref().is_some_and(|s| s.split == Split::Train);
    let mut gif_frames = Vec::with_capacity(cameras.len());
    for (i, cam) in cameras.iter().enumerate() {
        let mut rays = camera_rays(cam, near, far, reference.ndc.as_ref(), background);
        let appearance = if per_image {
            rays.image.iter_mut().for_each(|im| *im = i as u32);
            Appearance::PerImage
        } else {
            Appearance::Mean
        };
        let r = render_batch(model, &rays, cam.width, cam.height, config.eval.chunk, &device, &appearance);
        if let Some(layers) = &r.layers {
            layers.static_rgb.save_png(&out.join(format!("static_{i:03}.png")))?;
            layers.transient_rgb.save_png(&out.join(format!("transient_{i:03}.png")))?;
        }
        r.rgb.save_png(&out.join(format!("rgb_{i:03}.png")))?;
        grey_map(&r.depth, near, far, cam.width, cam.height, true).save_png(&out.join(format!("depth_{i:03}.png")))?;
        grey_map(&r.opacity, 0.0, 1.0, cam.width, cam.height, false)
            .save_png(&out.join(format!("opacity_{i:03}.png")))?;
        let rgba: Vec<u8> = r.rgb.to_rgb8().chunks(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect();
        let img = RgbaImage::from_raw(cam.width as u32, cam.height as u32, rgba).context("frame size")?;
        gif_frames.push(Frame::from_parts(img, 0, 0, Delay::from_numer_denom_ms(frame_ms.round().max(1.0) as u32, 1)));
    }
    let mut gif = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut gif, 10);
        enc.set_repeat(Repeat::Infinite).context("gif")?;
        enc.encode_frames(gif_frames).context("cannot encode the GIF")?;
    }
    nerf_data::atomic_write(&out.join("video.gif"), &gif)?;
    let mp4 = match encode_mp4(&out, 1000.0 / frame_ms) {
        Ok(()) => ", video.mp4".to_owned(),
        Err(why) => format!("; no MP4: {why}"),
    };
    println!(
        "render: {} cameras ({}) -> {} (rgb_*.png, depth_*.png, opacity_*.png, video.gif{mp4})",
        cameras.len(),
        args.path,
        out.display()
    );
    Ok(())
}

/// `video.mp4` from `rgb_*.png` with ffmpeg (H.264, yuv420p, even sizes), when ffmpeg runs.
fn encode_mp4(out: &std::path::Path, fps: f32) -> Result<(), String> {
    let result = std::process::Command::new("ffmpeg")
        .args(["-y", "-loglevel", "error", "-framerate", &format!("{fps}"), "-i"])
        .arg(out.join("rgb_%03d.png"))
        .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p"])
        .arg(out.join("video.mp4"))
        .output();
    match result {
        Err(_) => Err("ffmpeg is not on the PATH".into()),
        Ok(o) if !o.status.success() => Err(format!("ffmpeg failed: {}", String::from_utf8_lossy(&o.stderr).trim())),
        Ok(_) => Ok(()),
    }
}
