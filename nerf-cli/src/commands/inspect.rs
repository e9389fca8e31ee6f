//! `nerf-cli inspect (--config FILE | --data PATH) [--out FILE.png]`: what a scene holds and
//! where its cameras are (a picture of them with `--out`; nothing is written without it).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use nerf_core::config::{DataKind, DataSection, RunConfig, load_config};
use nerf_core::models::SceneModelConfig;
use nerf_core::train::human_bytes;
use nerf_data::{SceneSplit, Split, detect_kind, load_split};

use nerf_run::charts::camera_plot::{SPLIT_COLORS, plot_cameras};

/// Arguments of `inspect`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["config", "data"])))]
pub struct InspectArgs {
    /// A config whose [data] section names the scene.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// A scene folder (Blender, instant-ngp, LLFF or COLMAP layout, detected).
    #[arg(long, value_name = "PATH")]
    pub data: Option<PathBuf>,
    /// Write a picture of the cameras here (none without it: inspect writes nothing unasked).
    #[arg(long, value_name = "FILE.png")]
    pub out: Option<PathBuf>,
    /// Config overrides, as for fit.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

fn data_section(args: &InspectArgs) -> Result<(DataSection, Option<RunConfig>)> {
    if let Some(config) = &args.config {
        let config = load_config(config, &args.sets)?.config;
        return Ok((config.data.clone(), Some(config)));
    }
    let path = args.data.as_deref().context("--config or --data is required")?;
    let kind = detect_kind(path)?;
    Ok((DataSection { kind, path: path.display().to_string(), ..DataSection::default() }, None))
}

/// The shape a scene model config's `"auto"` values take on this scene, and its size.
fn model_sizes(config: &RunConfig, train: &SceneSplit) -> Option<String> {
    let shape = SceneModelConfig::from_run(config, train);
    let line = shape.describe()?;
    let params = shape.init(&burn::prelude::Device::flex()).num_params();
    Some(format!("  {line}; {params} params"))
}

fn describe(s: &SceneSplit) -> String {
    let f = &s.frames[0];
    let c = &f.camera;
    let b = s.camera_bounds().unwrap_or(s.scene_box);
    let fmt = |v: [f32; 3]| format!("({:.3}, {:.3}, {:.3})", v[0], v[1], v[2]);
    format!(
        "  {:<5} {:>4} frames  {}x{}  fx {:.2} fy {:.2} cx {:.1} cy {:.1}{}\n        \
         near {:.3} far {:.3}{}  camera centres {} .. {}\n        memory {} ({} rays)",
        s.split.to_string(),
        s.frames.len(),
        c.width,
        c.height,
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        if c.distortion.is_some() { "  (lens distortion)" } else { "" },
        s.near,
        s.far,
        if s.ndc.is_some() { " (NDC)" } else { "" },
        fmt(b.min),
        fmt(b.max),
        human_bytes(s.memory_bytes() as f64),
        s.num_rays(),
    )
}

/// How the loaded world sits in the file's own frame, where the loader moved it (LLFF's
/// recentring, a capture's normalisation), and the sparse points it came with.
fn source_frame(s: &SceneSplit) -> Option<String> {
    let t = &s.to_source;
    let mut lines = Vec::new();
    if *t != nerf_data::SourceTransform::IDENTITY {
        // Values that print as ±0.000 print as 0.000.
        let tidy = |v: f32| if v.abs() < 5e-4 { 0.0 } else { v };
        let centre = t.apply([0.0; 3]).map(tidy);
        let up = [0, 1, 2].map(|i| tidy(t.rotation[i][2]));
        lines.push(format!(
            "  normalised: the origin is ({:.3}, {:.3}, {:.3}) in the file's frame, +z is its ({:.3}, {:.3}, \
             {:.3}), one unit is {:.4} of its units",
            centre[0], centre[1], centre[2], up[0], up[1], up[2], t.scale
        ));
    }
    if !s.points.is_empty() {
        let inside =
            s.points.iter().filter(|p| (0..3).all(|k| p[k] >= s.scene_box.min[k] && p[k] <= s.scene_box.max[k]));
        lines.push(format!("  {} sparse points, {} inside the scene box", s.points.len(), inside.count()));
    }
    (!lines.is_empty()).then(|| lines.join("\n"))
}

pub(crate) fn inspect_command(args: &InspectArgs) -> Result<()> {
    let (mut data, config) = data_section(args)?;
    if data.kind == DataKind::Image {
        bail!("data.kind = \"image\" has no cameras to inspect; inspect takes a scene");
    }
    // Inspecting is for diagnosing: report missing images instead of stopping at them.
    data.skip_missing = true;
    let mut splits = Vec::new();
    let mut absent = Vec::new();
    for split in [Split::Train, Split::Val, Split::Test] {
        match load_split(&data, split) {
            Ok(s) => splits.push(s),
            Err(nerf_data::DataError::NotFound { path })
                if split != Split::Train && path.extension().is_some_and(|e| e == "json") =>
            {
                absent.push(format!("  {:<5} (no {})", split.to_string(), path.display()));
            }
            Err(e) => return Err(e.into()),
        }
    }
    let source = if data.path.is_empty() { "(procedural scene)".to_owned() } else { data.path.clone() };
    println!("scene {source}: {}", data.kind);
    let mut warnings: Vec<&String> = Vec::new();
    for s in &splits {
        println!("{}", describe(s));
        for w in &s.warnings {
            if !warnings.contains(&w) {
                warnings.push(w);
            }
        }
    }
    for line in &absent {
        println!("{line}");
    }
    for w in warnings {
        println!("  warning: {w}");
    }
    if let Some(s) = splits.first() {
        let b = s.scene_box;
        println!(
            "  scene box ({:.3}, {:.3}, {:.3}) .. ({:.3}, {:.3}, {:.3})",
            b.min[0], b.min[1], b.min[2], b.max[0], b.max[1], b.max[2]
        );
        if let Some(line) = source_frame(s) {
            println!("{line}");
        }
        if let Some(line) = config.as_ref().filter(|c| c.model.kind.is_scene()).and_then(|c| model_sizes(c, s)) {
            println!("{line}");
        }
    }
    // Where test is the same frames as val (LLFF, procedural, instant-ngp), draw it once.
    let same = |a: &SceneSplit, b: &SceneSplit| {
        a.frames.len() == b.frames.len() && a.frames.iter().zip(&b.frames).all(|(x, y)| x.camera == y.camera)
    };
    if splits.len() == 3 && same(&splits[1], &splits[2]) {
        println!("  (test holds the same frames as val; drawn as val)");
        splits.truncate(2);
    }
    let legend: Vec<String> = splits
        .iter()
        .zip(SPLIT_COLORS)
        .map(|(s, c)| format!("{} = rgb({}, {}, {})", s.split, c[0], c[1], c[2]))
        .collect();
    let Some(out) = &args.out else {
        println!("cameras: not drawn (give --out FILE.png for a picture of them)");
        return Ok(());
    };
    let with_colors: Vec<_> = splits.iter().zip(SPLIT_COLORS).collect();
    let (w, h, pixels) = plot_cameras(&with_colors);
    let pixels = pixels.iter().map(|&v| f32::from(v) / 255.0).collect();
    nerf_data::ImageData::new(w, h, pixels).save_png(out)?;
    println!(
        "cameras: {} (left: top view x-y, right: side view x-z; {}; grey: scene box{})",
        out.display(),
        legend.join(", "),
        if splits.first().is_some_and(|s| !s.points.is_empty()) { "; brown dots: sparse points" } else { "" }
    );
    Ok(())
}
