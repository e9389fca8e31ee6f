//! `nerf-cli export` end to end: fits of the procedural spheres exported as meshes and point
//! clouds, checked against the spheres, read back by an independent PLY reader (Python's
//! `plyfile`, `tests/scripts/read_ply.py`), the same on every backend; refusals.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::{assert_one_line_error, cli, ok, s};
use nerf_data::ProceduralScene;

fn scratch(name: &str) -> PathBuf {
    common::scratch("export", name)
}

/// quickstart-ngp, shorter: one fit shared by the tests of this file.
const NGP: &[&str] = &["--set", "train.steps=200", "--set", "data.image_size=24", "--set", "data.views=16"];

fn ngp_run() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let run = scratch("shared").join("ngp");
        let cfg = common::configs().join("quickstart-ngp.toml");
        let mut args = vec!["fit", "--config", s(&cfg), "--out", s(&run), "--quiet"];
        args.extend(NGP);
        ok(&cli(&args));
        run
    })
}

/// Signed distance to the union of the quickstart's spheres.
fn union_distance(p: [f64; 3]) -> f64 {
    ProceduralScene::default()
        .spheres
        .iter()
        .map(|s| {
            let d = [0, 1, 2].map(|k| p[k] - f64::from(s.centre[k]));
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - f64::from(s.radius)
        })
        .fold(f64::INFINITY, f64::min)
}

/// The union's volume by counting the centres of a 256³ lattice of cells in [−1, 1]³.
fn union_volume() -> f64 {
    let n = 256;
    let h = 2.0 / n as f64;
    let mut inside = 0usize;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let p = [i, j, k].map(|v| -1.0 + (v as f64 + 0.5) * h);
                inside += usize::from(union_distance(p) < 0.0);
            }
        }
    }
    inside as f64 * h * h * h
}

/// Vertices and faces of an OBJ file (this crate's writer; positions only).
fn read_obj(path: &Path) -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
    let text = std::fs::read_to_string(path).expect("obj");
    let (mut v, mut f) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let x: Vec<f64> = it.take(3).map(|t| t.parse().expect("number")).collect();
                v.push([x[0], x[1], x[2]]);
            }
            Some("f") => {
                let i: Vec<usize> =
                    it.map(|t| t.split('/').next().expect("index").parse::<usize>().expect("index") - 1).collect();
                f.push([i[0], i[1], i[2]]);
            }
            _ => {}
        }
    }
    (v, f)
}

fn volume(v: &[[f64; 3]], f: &[[usize; 3]]) -> f64 {
    f.iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| v[i]);
            a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) + a[2] * (b[0] * c[1] - b[1] * c[0])
        })
        .sum::<f64>()
        / 6.0
}

/// `read_ply.py`'s JSON for `path`.
fn read_ply(path: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scripts/read_ply.py");
    let out = std::process::Command::new("python3").arg(&script).arg(path).output().expect("python3 runs");
    assert!(out.status.success(), "read_ply.py: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("json")
}

#[test]
fn an_ngp_fit_of_the_spheres_exports_a_mesh_on_them_and_a_point_cloud_near_them() {
    let dir = scratch("spheres");
    let (obj, pc) = (dir.join("spheres.obj"), dir.join("points.ply"));
    let args = ["--threshold", "4", "--largest", "1", "--resolution", "64", "--points", "3000"];
    let mut cmd = vec!["export", "--run", s(ngp_run()), "--mesh", s(&obj), "--pointcloud", s(&pc)];
    cmd.extend(args);
    let stdout = ok(&cli(&cmd));
    assert!(stdout.contains("kept the largest 1") && stdout.contains("0 open and 0 non-manifold edges"), "{stdout}");
    let (v, f) = read_obj(&obj);
    let d: Vec<f64> = v.iter().map(|p| union_distance(*p).abs()).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let near = d.iter().filter(|&&x| x < 2.0 / 64.0 * 2.0).count() as f64 / d.len() as f64;
    let (got, want) = (volume(&v, &f), union_volume());
    // Measured (200 steps, 24 px views, cell 1/32): mean |d| 0.039, 80 % within two cells,
    // volume 0.634 against 0.663. A trained field, not the exact one (tests/tests/export.rs
    // checks the extraction itself to a cell): the bars are loose, but a mesh in the wrong
    // frame, at the wrong level or of the wrong field misses them by far.
    eprintln!("mesh: {} vertices, mean |d| {mean:.4}, within 2 cells {near:.3}, volume {got:.4} vs {want:.4}", v.len());
    assert!(mean < 0.06, "mean distance {mean}");
    assert!(near > 0.7, "{near}");
    assert!((got - want).abs() / want < 0.1, "volume {got} vs {want}");
    // The point cloud: expected depths of opaque training pixels, just inside the spheres.
    let cloud = read_points(&pc);
    assert!(cloud.len() > 1000 && cloud.len() <= 3000, "{}", cloud.len());
    let d: Vec<f64> = cloud.iter().map(|p| union_distance(*p)).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let near = d.iter().filter(|x| x.abs() < 0.1).count() as f64 / d.len() as f64;
    eprintln!("points: {} points, mean signed distance {mean:.4}, within 0.1: {near:.3}", cloud.len());
    assert!(mean.abs() < 0.05 && near > 0.9, "mean {mean}, near {near}");
}

/// The positions of a point-cloud PLY (binary little endian, float x y z then uchar rgb), read
/// by `read_ply.py` where plyfile is installed and by this parser otherwise.
fn read_points(path: &Path) -> Vec<[f64; 3]> {
    let bytes = std::fs::read(path).expect("ply");
    let end = bytes.windows(11).position(|w| w == b"end_header\n").expect("header") + 11;
    bytes[end..]
        .chunks_exact(15)
        .map(|r| [0, 1, 2].map(|k| f64::from(f32::from_le_bytes(r[k * 4..k * 4 + 4].try_into().expect("4 bytes")))))
        .collect()
}

#[test]
#[cfg_attr(nerf_no_plyfile, ignore = "python3's plyfile is absent: pip install plyfile")]
fn plyfile_reads_the_mesh_and_the_points_as_written() {
    let dir = scratch("plyfile");
    let (ply, obj, pc) = (dir.join("m.ply"), dir.join("m.obj"), dir.join("p.ply"));
    // Smoothed (Taubin moves vertices, never the connectivity): still closed, as both writers say.
    let same = ["--threshold", "4", "--resolution", "48", "--points", "500", "--smooth", "3"];
    for out in [["--mesh", s(&ply)], ["--mesh", s(&obj)]] {
        let mut cmd = vec!["export", "--run", s(ngp_run())];
        cmd.extend(out);
        cmd.extend(same);
        ok(&cli(&cmd));
    }
    let mut cmd = vec!["export", "--run", s(ngp_run()), "--pointcloud", s(&pc)];
    cmd.extend(same);
    ok(&cli(&cmd));
    let mesh = read_ply(&ply);
    let (v, f) = read_obj(&obj);
    assert_eq!(mesh["format"], "<");
    assert_eq!(mesh["elements"]["vertex"].as_u64(), Some(v.len() as u64));
    assert_eq!(mesh["elements"]["face"].as_u64(), Some(f.len() as u64));
    let props: Vec<&str> =
        mesh["vertex_properties"].as_array().expect("list").iter().filter_map(|p| p.as_str()).collect();
    assert_eq!(props, ["x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"]);
    assert_eq!(mesh["max_index"].as_u64(), Some(v.len() as u64 - 1));
    assert_eq!(mesh["bad_edges"].as_u64(), Some(0), "closed and manifold");
    // The same geometry as the OBJ (written by the other writer), to the OBJ's printed digits.
    let positions = mesh["vertices"].as_array().expect("vertices");
    for (a, b) in positions.iter().zip(&v).step_by(37) {
        let a: Vec<f64> = a.as_array().expect("xyz").iter().filter_map(|x| x.as_f64()).collect();
        assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-6), "{a:?} vs {b:?}");
    }
    let want = volume(&v, &f);
    assert!((mesh["volume"].as_f64().expect("volume") - want).abs() < 1e-6 * want.abs().max(1.0));
    // Vertex colours are the spheres' (red, green, blue: a mean with every channel present).
    let c: Vec<f64> = mesh["color_mean"].as_array().expect("rgb").iter().filter_map(|x| x.as_f64()).collect();
    assert!(c.iter().all(|&x| x > 0.1 && x < 0.9), "{c:?}");
    assert!(mesh["comments"][0].as_str().is_some_and(|t| t.contains("world frame")));
    // The point cloud: plyfile's positions are this test's parser's.
    let points = read_ply(&pc);
    assert_eq!(points["vertex_properties"], serde_json::json!(["x", "y", "z", "red", "green", "blue"]));
    let mine = read_points(&pc);
    let theirs = points["vertices"].as_array().expect("vertices");
    assert_eq!(theirs.len(), mine.len());
    for (a, b) in theirs.iter().zip(&mine) {
        // Both are the file's f32 values (JSON's decimal digits round-trip them as f32).
        let a: Vec<f32> = a.as_array().expect("xyz").iter().filter_map(|x| x.as_f64()).map(|x| x as f32).collect();
        assert_eq!(a, b.map(|x| x as f32).to_vec());
    }
}

/// Vertices and volume of `export --mesh` on `backend`.
fn mesh_on(backend: &str, dir: &Path) -> (usize, f64) {
    let obj = dir.join(format!("{backend}.obj"));
    let cmd = ["export", "--run", s(ngp_run()), "--mesh", s(&obj), "--threshold", "4", "--resolution", "48"];
    let mut cmd = cmd.to_vec();
    cmd.extend(["--no-colors", "--backend", backend]);
    let stdout = ok(&cli(&cmd));
    assert!(stdout.contains(&format!("on {backend}")), "{stdout}");
    let (v, f) = read_obj(&obj);
    (v.len(), volume(&v, &f))
}

/// The backends' densities agree to ~1e-6, so only lattice points within that of the
/// threshold could change sides: the meshes agree to a fraction of a percent.
fn assert_same_mesh_as_flex(backend: &str) {
    let dir = scratch(backend);
    let (a, b) = (mesh_on("flex", &dir), mesh_on(backend, &dir));
    assert!((a.0 as f64 - b.0 as f64).abs() <= 0.002 * a.0 as f64, "{a:?} vs {b:?}");
    assert!((a.1 - b.1).abs() <= 1e-3 * a.1, "{a:?} vs {b:?}");
}

#[test]
fn the_mesh_is_the_same_on_flex_and_ndarray() {
    assert_same_mesh_as_flex("ndarray");
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver: wgpu cannot run here")]
fn the_mesh_is_the_same_on_wgpu() {
    assert_same_mesh_as_flex("wgpu");
}

#[test]
fn nerf_runs_export_and_mpi_and_image_runs_are_refused() {
    let dir = scratch("kinds");
    let cfg = common::configs().join("quickstart.toml");
    // A small NeRF on the spheres, long enough to see them.
    let nerf = dir.join("nerf");
    let fit = |run: &Path, sets: &[&str]| {
        let mut args = vec!["fit", "--config", s(&cfg), "--out", s(run), "--quiet"];
        for set in sets {
            args.extend(["--set", set]);
        }
        ok(&cli(&args));
    };
    fit(
        &nerf,
        &[
            "train.steps=150",
            "data.image_size=24",
            "model.nerf.width=32",
            "model.nerf.depth=2",
            "model.nerf.skips=[]",
            "model.nerf.fine_samples=0",
            "eval.val_images=1",
        ],
    );
    // Barely trained, its densities peak below 1 (softplus): `auto` finds its level.
    let ply = dir.join("nerf.ply");
    let stdout = ok(&cli(&["export", "--run", s(&nerf), "--mesh", s(&ply), "--resolution", "32"]));
    assert!(
        stdout.contains("export: mesh of") && stdout.contains("(auto: half the median") && ply.is_file(),
        "{stdout}"
    );
    // An MPI holds no density in space.
    let mpi = dir.join("mpi");
    fit(&mpi, &["model.kind=\"mpi\"", "model.mpi.planes=4", "train.steps=2", "train.batch_size=64"]);
    let out = cli(&["export", "--run", s(&mpi), "--mesh", s(&dir.join("mpi.ply"))]);
    assert_one_line_error(&out, "multiplane image has no density field");
    assert!(!dir.join("mpi.ply").exists());
    // An image fit is not a scene.
    let image = dir.join("image");
    let image_cfg = common::configs().join("image-pe.toml");
    ok(&cli(&["fit", "--config", s(&image_cfg), "--out", s(&image), "--quiet", "--set", "train.steps=2"]));
    assert_one_line_error(&cli(&["export", "--run", s(&image), "--mesh", s(&dir.join("i.ply"))]), "image fit");
}

#[test]
fn bad_export_arguments_get_one_clear_line_and_write_nothing() {
    let dir = scratch("bad");
    let run = s(ngp_run());
    let out = dir.join("m.ply");
    let o = s(&out);
    assert_one_line_error(&cli(&["export", "--run", run, "--mesh", s(&dir.join("m.stl"))]), ".ply or .obj");
    assert_one_line_error(&cli(&["export", "--run", run, "--pointcloud", s(&dir.join("p.obj"))]), "end in .ply");
    assert_one_line_error(&cli(&["export", "--run", run, "--mesh", o, "--resolution", "4"]), "--resolution 4");
    let high = cli(&["export", "--run", run, "--mesh", o, "--threshold", "1e9", "--resolution", "16"]);
    assert_one_line_error(&high, "crosses no surface");
    assert_one_line_error(&cli(&["export", "--run", run, "--mesh", o, "--min-opacity", "0"]), "--min-opacity");
    assert_one_line_error(&cli(&["export", "--run", s(&dir.join("missing")), "--mesh", o]), "missing");
    let elsewhere = cli(&["export", "--run", run, "--mesh", o, "--data", s(&dir)]);
    assert_one_line_error(&elsewhere, "the procedural scene, which has no files");
    assert!(!out.exists());
    // Neither --mesh nor --pointcloud: clap's usage error.
    let none = cli(&["export", "--run", run]);
    assert_eq!(none.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&none.stderr).contains("--mesh"));
    let word = cli(&["export", "--run", run, "--mesh", o, "--threshold", "high"]);
    assert_eq!(word.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&word.stderr).contains("neither `auto` nor a finite number"));
}
