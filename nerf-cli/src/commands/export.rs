//! `nerf-cli export --run RUN_DIR [--mesh OUT.ply|OUT.obj] [--pointcloud OUT.ply] [--resolution N]
//! [--threshold auto|SIGMA] [--smooth N] [--largest K] [--points N] [--min-opacity A] [--backend B]`
//!
//! A mesh (the density's level set on a lattice over the model's box, vertex colours rendered
//! along the normals) and a point cloud (the training views' expected-depth points), written
//! in the scene's own world coordinates: the frame its poses are given in, with NDC and the
//! loader's normalisation (LLFF's rescale and recentring) undone, so that they line up with
//! the cameras in MeshLab, Blender or COLMAP's viewer. NeRF and ngp runs; an MPI is refused.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use nerf_core::config::ModelKind;
use nerf_core::export::error::ExportError;
use nerf_core::export::obj::mesh_obj;
use nerf_core::export::ply::{mesh_ply, points_ply};
use nerf_core::export::{
    MeshOptions, ModelProbe, PointCloudOptions, Threshold, ToWorld, auto_threshold, mesh_box, mesh_field, point_cloud,
};
use nerf_data::{Split, load_split};
use nerf_run::run::open::scene_run_config;
use nerf_run::run::scene_checkpoint::load_scene_model;

use crate::args::BackendArg;
use crate::backend;

/// Expected-depth points that `--threshold auto` reads the density at.
pub const AUTO_THRESHOLD_POINTS: usize = 4096;
/// The most smoothing iterations `--smooth` takes (Taubin smoothing converges in tens).
pub const MAX_SMOOTH: u64 = 1000;
/// The most points `--points` takes (each is 27 bytes of PLY and a rendered pixel).
pub const MAX_POINTS: u64 = 100_000_000;

/// Arguments of `export`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("what").required(true).multiple(true).args(["mesh", "pointcloud"])))]
pub struct ExportArgs {
    /// The run directory (config.toml + checkpoint).
    #[arg(long, value_name = "RUN_DIR")]
    pub run: PathBuf,
    /// Write the mesh here: `.ply` (binary, with normals and vertex colours) or `.obj`.
    #[arg(long, value_name = "OUT.ply|OUT.obj")]
    pub mesh: Option<PathBuf>,
    /// Write the point cloud here (binary PLY with colours).
    #[arg(long, value_name = "OUT.ply")]
    pub pointcloud: Option<PathBuf>,
    /// Mesh lattice cells along the longest side of the model's box (8 ..= 1024).
    #[arg(long, default_value_t = 256)]
    pub resolution: usize,
    /// The density the surface is cut at; `auto` = half the median density at the training
    /// views' expected-depth points (where the renders stop), explained in docs/results/export.md.
    #[arg(long, default_value = "auto", value_name = "auto|SIGMA")]
    pub threshold: Threshold,
    /// Taubin (λ|μ Laplacian) smoothing iterations of the mesh; 0 = none; at most 1000.
    #[arg(long, default_value_t = 0, value_name = "N",
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(0..=MAX_SMOOTH))]
    pub smooth: usize,
    /// Keep only the K largest connected components (by triangles), dropping floaters; 0 = all.
    #[arg(long, default_value_t = 0, value_name = "K")]
    pub largest: usize,
    /// Leave the mesh's vertices uncoloured (skips one render ray per vertex).
    #[arg(long)]
    pub no_colors: bool,
    /// Points in the point cloud, at most (1 ..= 10⁸).
    #[arg(long, default_value_t = 200_000, value_name = "N",
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_POINTS))]
    pub points: usize,
    /// A training pixel gives a point where its rendered opacity is at least this.
    #[arg(long, default_value_t = 0.9, value_name = "A")]
    pub min_opacity: f32,
    /// Seeds the order in which training pixels are visited.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run on this backend instead of the run's own.
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    /// Point the model at another copy of its scene (same format).
    #[arg(long, value_name = "PATH")]
    pub data: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum MeshFormat {
    Ply,
    Obj,
}

fn mesh_format(path: &Path) -> Result<MeshFormat> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("ply") => Ok(MeshFormat::Ply),
        Some("obj") => Ok(MeshFormat::Obj),
        _ => bail!("--mesh {}: the file name must end in .ply or .obj", path.display()),
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    nerf_data::atomic_write(path, bytes)?;
    Ok(())
}

pub(crate) fn export_command(args: &ExportArgs) -> Result<()> {
    let started = Instant::now();
    let format = args.mesh.as_deref().map(mesh_format).transpose()?;
    if let (Some(mesh), Some(cloud)) = (&args.mesh, &args.pointcloud)
        && same_file(mesh, cloud)
    {
        bail!("--mesh and --pointcloud both name {}: the second would replace the first", mesh.display());
    }
    if let Some(p) = args.pointcloud.as_deref().filter(|p| p.extension().is_none_or(|e| e != "ply")) {
        bail!("--pointcloud {}: the file name must end in .ply", p.display());
    }
    if !(args.min_opacity > 0.0 && args.min_opacity <= 1.0) {
        bail!("--min-opacity {} must lie in (0, 1]", args.min_opacity);
    }
    let config = scene_run_config(&args.run, args.data.as_deref(), "export")?;
    if config.model.kind == ModelKind::Mpi {
        bail!("{}: {}", args.run.display(), ExportError::NoDensityField);
    }
    let backend = args.backend.map_or(config.backend, Into::into);
    let device = backend::usable_device(backend)?;
    let (model, _) = load_scene_model(&args.run, &device)?;
    let train = load_split(&config.data, Split::Train)?;
    let probe = ModelProbe::new(&model, &device, config.eval.chunk)?;
    let to_world = ToWorld::of(&train);
    let comment = format!(
        "nerf-cli export of {} ({} model, {} scene); coordinates: the scene's own world frame",
        args.run.display(),
        config.model.kind,
        config.data.kind
    );
    let cloud_options = |count| PointCloudOptions { count, min_opacity: args.min_opacity, seed: args.seed };
    // The point cloud (in the model's coordinates until written), rendered once: pixels are
    // visited in the same seeded order for any count, so its first points are also the ones
    // `--threshold auto` reads.
    let cloud = args.pointcloud.as_ref().map(|_| {
        let t0 = Instant::now();
        (point_cloud(&probe, &train, cloud_options(args.points)), t0.elapsed().as_secs_f64())
    });
    if let (Some(path), Some(format)) = (&args.mesh, format) {
        let t0 = Instant::now();
        let (threshold, how) = match args.threshold {
            Threshold::Value(v) => (v, "given".to_string()),
            Threshold::Auto => {
                let own;
                let sample = match &cloud {
                    Some((c, _)) if args.points >= AUTO_THRESHOLD_POINTS => c,
                    _ => {
                        own = point_cloud(&probe, &train, cloud_options(AUTO_THRESHOLD_POINTS));
                        &own
                    }
                };
                let points = &sample.points[..sample.points.len().min(AUTO_THRESHOLD_POINTS)];
                let value = auto_threshold(&probe, points)
                    .ok_or(ExportError::NoOpaquePixels { tried: sample.rendered, min_opacity: args.min_opacity })?;
                (
                    value,
                    format!(
                        "auto: half the median density at {} expected-depth points of training pixels",
                        points.len()
                    ),
                )
            }
        };
        let options = MeshOptions {
            resolution: args.resolution,
            smooth: args.smooth,
            largest: args.largest,
            colors: !args.no_colors,
        };
        let (mut mesh, report) = mesh_field(&probe, mesh_box(&model, &train), threshold, &options)?;
        to_world.mesh(&mut mesh);
        let comment = format!("{comment}\nthreshold {threshold} ({how}); lattice {}", report.lattice.replace('×', "x"));
        match format {
            MeshFormat::Ply => write(path, &mesh_ply(&mesh, &comment)?)?,
            MeshFormat::Obj => write(path, mesh_obj(&mesh, &comment).as_bytes())?,
        }
        let (open, nonmanifold) = mesh.open_and_nonmanifold_edges();
        let kept = if args.largest > 0 {
            format!(", kept the largest {}", args.largest.min(report.components))
        } else {
            String::new()
        };
        println!(
            "export: mesh of {} vertices, {} triangles ({} components{kept}; {} open and {} non-manifold edges) at \
             σ = {threshold:.4} ({how}) on a {} lattice of cell {:.4}; {} lattice points of {} inside; {:.1} s -> {}",
            mesh.vertices.len(),
            mesh.triangles.len(),
            report.components,
            open,
            nonmanifold,
            report.lattice,
            report.cell,
            report.inside.0,
            report.inside.1,
            t0.elapsed().as_secs_f64(),
            path.display()
        );
        if report.unseen > 0 {
            println!("export: {} vertices saw no colour along their normal and are grey", report.unseen);
        }
    }
    if let (Some(path), Some((mut cloud, seconds))) = (&args.pointcloud, cloud) {
        if cloud.points.is_empty() {
            return Err(ExportError::NoOpaquePixels { tried: cloud.rendered, min_opacity: args.min_opacity }.into());
        }
        to_world.points(&mut cloud);
        let note = format!("{comment}\nexpected depth of training pixels of opacity >= {}", args.min_opacity);
        write(path, &points_ply(&cloud, &note)?)?;
        println!(
            "export: point cloud of {} points from {} training pixels rendered (opacity ≥ {}); {:.1} s -> {}",
            cloud.points.len(),
            cloud.rendered,
            args.min_opacity,
            seconds,
            path.display()
        );
    }
    println!("export: done in {:.1} s on {backend}", started.elapsed().as_secs_f64());
    Ok(())
}

/// Whether two output paths name one file: the same path, or the same name in the same
/// (existing) folder however it is spelled.
fn same_file(a: &Path, b: &Path) -> bool {
    let resolved = |p: &Path| {
        let parent = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        parent.canonicalize().ok().map(|d| d.join(p.file_name().unwrap_or_default()))
    };
    a == b || resolved(a).is_some_and(|r| Some(r) == resolved(b))
}
