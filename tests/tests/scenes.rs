//! The scene loaders on the real data in `../shared/data` (lego, fern, fox), and their typed
//! errors on broken copies made in a temporary folder.

use std::path::{Path, PathBuf};

use nerf_data::formats::blender::load_blender;
use nerf_data::formats::colmap::{self, ModelFiles, read_model, write_model};
use nerf_data::formats::instant_ngp::load_instant_ngp;
use nerf_data::formats::llff::load_llff;
use nerf_data::{BatchOptions, DataError, DataKind, DataSection, Rng, Split, detect_kind, npy_bytes};
use nerf_tests::shared_data;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nerf-scenes-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

fn norm(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn lego_100_loads_as_published() {
    let root = shared_data("lego_100_loads_as_published", "nerf_synthetic/lego_100");
    assert_eq!(detect_kind(&root).expect("layout"), DataKind::Blender);
    let train = load_blender(&root, Split::Train, &DataSection::default()).expect("train");
    assert_eq!(train.frames.len(), 100);
    let cam = &train.frames[0].camera;
    assert_eq!((cam.width, cam.height), (100, 100));
    let angle: f64 = 0.6911112070083618; // lego's camera_angle_x
    let want_f = (0.5 * 100.0 / (0.5 * angle).tan()) as f32;
    assert!((cam.fx - want_f).abs() < 1e-3, "{} vs {want_f}", cam.fx);
    // Lego's cameras sit on a sphere of radius ~4.03 around the object.
    for f in &train.frames {
        let r = norm(f.camera.centre());
        assert!((r - 4.031).abs() < 0.01, "camera radius {r}");
        assert_eq!(f.image.channels, 4, "RGBA kept for background compositing");
    }
    assert_eq!((train.near, train.far), (2.0, 6.0));
    // Composited on white: a corner pixel is transparent, hence white.
    assert_eq!(train.frames[0].image.rgb(0, [1.0; 3]), [1.0; 3]);
    assert_eq!(train.frames[0].image.rgb(0, [0.0; 3]), [0.0; 3]);
    // Ray batches: the lego's centre pixel is opaque in most views.
    let batch =
        train.sample_rays(&mut Rng::new(0, 0), 512, BatchOptions { crop_fraction: 0.5, random_background: false });
    let non_white = (0..batch.len()).filter(|&i| batch.colors[i * 3..i * 3 + 3].iter().any(|&c| c < 0.95)).count();
    assert!(non_white > 256, "the central crop should mostly hit the lego: {non_white}/512");
    // Downscale on load: the area filter halves the size and the focal length.
    let half = load_blender(&root, Split::Val, &DataSection { downscale: 2, ..DataSection::default() }).expect("val/2");
    let c = &half.frames[0].camera;
    assert_eq!((c.width, c.height), (50, 50));
    assert!((c.fx - want_f / 2.0).abs() < 1e-3);
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn one_split_needs_only_its_own_files() {
    let root = shared_data("one_split_needs_only_its_own_files", "nerf_synthetic/lego_100");
    let dir = scratch("val-only");
    std::fs::copy(root.join("transforms_val.json"), dir.join("transforms_val.json")).expect("copy json");
    std::fs::create_dir_all(dir.join("val")).expect("mkdir");
    for e in std::fs::read_dir(root.join("val")).expect("val dir") {
        let p = e.expect("entry").path();
        std::fs::copy(&p, dir.join("val").join(p.file_name().expect("name"))).expect("copy png");
    }
    let val = load_blender(&dir, Split::Val, &DataSection::default()).expect("val alone");
    assert!(!val.frames.is_empty());
    let e = load_blender(&dir, Split::Train, &DataSection::default()).expect_err("no train");
    assert!(e.to_string().contains("transforms_train.json"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn fern_follows_the_llff_conventions() {
    let root = shared_data("fern_follows_the_llff_conventions", "nerf_llff_data/fern");
    assert_eq!(detect_kind(&root).expect("layout"), DataKind::Llff);
    let opts = DataSection::default();
    let train = load_llff(&root, Split::Train, &opts).expect("train");
    let test = load_llff(&root, Split::Test, &opts).expect("test");
    // 20 images, llffhold = 8: frames 0, 8, 16 are held out.
    assert_eq!((train.frames.len(), test.frames.len()), (17, 3));
    assert_eq!(test.frames[1].name, "images_8/image008.png");
    let c = &train.frames[0].camera;
    assert_eq!((c.width, c.height), (504, 378));
    // hwf = (3024, 4032, 3260.5) at full size; images_8 is 1/8.
    assert!((c.fx - 3260.526 / 8.0).abs() < 0.05, "{}", c.fx);
    // Recentred: the mean centre is the origin, cameras look down −z (forward-facing).
    let all: Vec<_> = train.frames.iter().chain(&test.frames).collect();
    let mean = (0..3).map(|k| all.iter().map(|f| f.camera.centre()[k]).sum::<f32>() / 20.0).collect::<Vec<_>>();
    assert!(mean.iter().all(|m| m.abs() < 1e-4), "mean centre {mean:?}");
    for f in &all {
        assert!(f.camera.c2w[2][2] > 0.95, "camera z axis {:?}", f.camera.c2w);
    }
    // NDC: near 0, far 1, and rays start on the near plane z = −1.
    assert_eq!((train.near, train.far), (0.0, 1.0));
    let rays = train.image_rays(0, 0, 10);
    assert!((0..10).all(|i| (rays.origins[i * 3 + 2] + 1.0).abs() < 1e-5));
    // Without NDC: metric bounds, rescaled so the nearest bound is 1/0.75.
    let metric = load_llff(&root, Split::Train, &DataSection { ndc: false, ..opts }).expect("no ndc");
    assert!((metric.near - 0.9 / 0.75).abs() < 1e-4, "{}", metric.near);
    assert!(metric.ndc.is_none() && metric.far > metric.near);
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn llff_to_source_undoes_the_rescale_and_recentring() {
    // The oracle is the file itself: column 3 of each 3×5 pose in poses_bounds.npy is the
    // camera centre in the capture's own frame; to_source must take the loaded centre there.
    let root = shared_data("llff_to_source_undoes_the_rescale_and_recentring", "nerf_llff_data/fern");
    let raw = nerf_data::read_npy(&root.join("poses_bounds.npy")).expect("npy");
    let train = load_llff(&root, Split::Train, &DataSection::default()).expect("train");
    assert_ne!(train.to_source, nerf_data::SourceTransform::IDENTITY);
    // Training frames are every image but 0, 8 and 16, in order.
    let kept: Vec<usize> = (0..20).filter(|i| i % 8 != 0).collect();
    for (f, &i) in train.frames.iter().zip(&kept) {
        let row = &raw.data[i * 17..i * 17 + 15];
        let file_centre = [row[3], row[8], row[13]].map(|v| v as f32);
        let back = train.to_source.apply(f.camera.centre());
        let err = (0..3).map(|k| (back[k] - file_centre[k]).abs()).fold(0.0f32, f32::max);
        assert!(err < 1e-4 * norm(file_centre).max(1.0), "{}: {back:?} vs {file_centre:?}", f.name);
    }
    // The other loaders keep the file's frame.
    let lego = shared_data("llff_to_source_undoes_the_rescale_and_recentring", "nerf_synthetic/lego_100");
    let lego = load_blender(&lego, Split::Val, &DataSection::default()).expect("lego");
    assert_eq!(lego.to_source, nerf_data::SourceTransform::IDENTITY);
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn fox_names_its_missing_images_or_skips_them_when_asked() {
    let root = shared_data("fox_names_its_missing_images_or_skips_them_when_asked", "instant_ngp/fox");
    assert_eq!(detect_kind(&root).expect("layout"), DataKind::InstantNgp);
    let e = load_instant_ngp(&root, Split::Train, &DataSection::default()).expect_err("17 missing");
    match &e {
        DataError::MissingImages { total, missing, .. } => {
            assert_eq!((*total, missing.len()), (67, 17));
            assert!(missing.contains(&"images/0005.jpg".to_owned()));
        }
        other => panic!("expected MissingImages, got {other}"),
    }
    assert!(e.to_string().contains("17 of 67") && e.to_string().contains("skip_missing"), "{e}");
    let opts = DataSection { skip_missing: true, downscale: 8, ..DataSection::default() };
    let train = load_instant_ngp(&root, Split::Train, &opts).expect("train");
    let val = load_instant_ngp(&root, Split::Val, &opts).expect("val");
    assert_eq!(train.frames.len() + val.frames.len(), 50);
    assert!(train.warnings.iter().any(|w| w.contains("skipped 17 of 67")));
    let c = &train.frames[0].camera;
    assert_eq!((c.width, c.height), (135, 240));
    assert!((c.fx - 1375.52 / 8.0).abs() < 1e-3 && (c.cy - 965.268 / 8.0).abs() < 1e-3);
    assert!(c.distortion.is_some_and(|d| (d.k1 - 0.0578421).abs() < 1e-6), "k1..p2 are applied to rays");
    // aabb_scale 4, default scale 0.33: a cube of side 4/0.33 around the origin.
    assert!((train.scene_box.max[0] - 2.0 / 0.33).abs() < 1e-3);
}

fn write_png(path: &Path, w: u32, h: u32) {
    let img = image::RgbaImage::from_pixel(w, h, image::Rgba([10, 20, 30, 255]));
    img.save(path).expect("png");
}

fn tiny_blender(dir: &Path, frames: &str) {
    std::fs::create_dir_all(dir.join("train")).expect("mkdir");
    write_png(&dir.join("train/a.png"), 4, 4);
    write_png(&dir.join("train/b.png"), 4, 4);
    std::fs::write(dir.join("transforms_train.json"), format!("{{\"camera_angle_x\": 0.7, \"frames\": [{frames}]}}"))
        .expect("json");
}

const EYE: &str = "[[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]";

#[test]
fn broken_scenes_give_typed_errors_naming_file_frame_or_key() {
    let dir = scratch("broken");
    let load = |d: &Path| load_blender(d, Split::Train, &DataSection::default());

    let ok = dir.join("ok");
    tiny_blender(&ok, &format!("{{\"file_path\": \"./train/a\", \"transform_matrix\": {EYE}}}"));
    assert_eq!(load(&ok).expect("valid").frames.len(), 1);

    let bad_json = dir.join("json");
    tiny_blender(&bad_json, "{\"file_path\": \"./train/a\",\n \"transform_matrix\": }");
    let e = load(&bad_json).expect_err("json");
    assert!(
        matches!(e, DataError::Json { .. })
            && e.to_string().contains("transforms_train.json")
            && e.to_string().contains("line 2"),
        "{e}"
    );

    let not4 = dir.join("3x3");
    tiny_blender(&not4, "{\"file_path\": \"./train/a\", \"transform_matrix\": [[1,0,0],[0,1,0],[0,0,1]]}");
    let e = load(&not4).expect_err("3x3");
    assert!(matches!(e, DataError::BadTransform { .. }) && e.to_string().contains("./train/a"), "{e}");

    let nan = dir.join("nan");
    tiny_blender(
        &nan,
        "{\"file_path\": \"./train/b\", \"transform_matrix\": [[1,0,0,0],[0,\"NaN\",0,0],[0,0,1,4],[0,0,0,1]]}",
    );
    let e = load(&nan).expect_err("nan");
    assert!(e.to_string().contains("frame `./train/b`") && e.to_string().contains("[1][1]"), "{e}");

    let mixed = dir.join("mixed");
    tiny_blender(
        &mixed,
        &format!(
            "{{\"file_path\": \"./train/a\", \"transform_matrix\": {EYE}}}, \
             {{\"file_path\": \"./train/b\", \"transform_matrix\": {EYE}}}"
        ),
    );
    write_png(&mixed.join("train/b.png"), 6, 4);
    let e = load(&mixed).expect_err("mixed");
    assert!(
        matches!(e, DataError::MixedSizes { .. })
            && e.to_string().contains("./train/b")
            && e.to_string().contains("6x4"),
        "{e}"
    );

    let empty = dir.join("empty");
    tiny_blender(&empty, "");
    assert!(matches!(load(&empty).expect_err("empty"), DataError::EmptySplit { .. }));

    let missing = dir.join("missing");
    tiny_blender(&missing, &format!("{{\"file_path\": \"./train/zz\", \"transform_matrix\": {EYE}}}"));
    let e = load(&missing).expect_err("missing");
    assert!(matches!(e, DataError::MissingImages { .. }) && e.to_string().contains("./train/zz"), "{e}");

    let truncated = dir.join("truncated");
    tiny_blender(&truncated, &format!("{{\"file_path\": \"./train/a\", \"transform_matrix\": {EYE}}}"));
    let bytes = std::fs::read(truncated.join("train/a.png")).expect("png");
    std::fs::write(truncated.join("train/a.png"), &bytes[..bytes.len() / 2]).expect("truncate");
    let e = load(&truncated).expect_err("truncated");
    assert!(matches!(e, DataError::Decode { .. }) && e.to_string().contains("a.png"), "{e}");

    // LLFF: wrong shape and wrong dtype.
    let llff = dir.join("llff");
    std::fs::create_dir_all(llff.join("images_8")).expect("mkdir");
    std::fs::write(llff.join("poses_bounds.npy"), npy_bytes(&[2, 16], &[1.0; 32])).expect("npy");
    let e = load_llff(&llff, Split::Train, &DataSection::default()).expect_err("shape");
    assert!(matches!(e, DataError::Npy { .. }) && e.to_string().contains("(N, 17)"), "{e}");
    let mut int = npy_bytes(&[2, 17], &[1.0; 34]);
    let at = int.windows(3).position(|w| w == b"<f8").expect("descr");
    int[at + 1] = b'i';
    std::fs::write(llff.join("poses_bounds.npy"), int).expect("npy");
    let e = load_llff(&llff, Split::Train, &DataSection::default()).expect_err("dtype");
    assert!(e.to_string().contains("poses_bounds.npy") && e.to_string().contains("<i8"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A three-image LLFF folder (`images_8`, 4×4 PNGs) whose poses are the identity in this
/// project's axes, 0.1 apart along x, with `(h, w, f) = (32, 32, 40)` and bounds 1 .. 5;
/// `edit(row, values)` changes a row first.
fn tiny_llff(dir: &Path, edit: impl Fn(usize, &mut [f64])) {
    std::fs::create_dir_all(dir.join("images_8")).expect("mkdir");
    let mut data = Vec::new();
    for (i, name) in ["a", "b", "c"].iter().enumerate() {
        write_png(&dir.join(format!("images_8/{name}.png")), 4, 4);
        // [down, right, back] columns: right = x, down = −y, back = z.
        let mut row =
            [0.0, 1.0, 0.0, 0.1 * i as f64, 32.0, -1.0, 0.0, 0.0, 0.0, 32.0, 0.0, 0.0, 1.0, 0.0, 40.0, 1.0, 5.0];
        edit(i, &mut row);
        data.extend(row);
    }
    std::fs::write(dir.join("poses_bounds.npy"), npy_bytes(&[3, 17], &data)).expect("npy");
}

#[test]
fn llff_cameras_that_cannot_make_rays_are_refused_naming_the_image() {
    let dir = scratch("llff-cameras");
    let load = |d: &Path, split| load_llff(d, split, &DataSection::default());
    let ok = dir.join("ok");
    tiny_llff(&ok, |_, _| {});
    assert_eq!(load(&ok, Split::Train).expect("valid").frames.len(), 2, "frame 0 is held out");
    // (row to break, the change, what the error must say). Row 1 (b.png) is a training frame.
    // (what, how a row is broken, what the error must say).
    type Case = (&'static str, fn(&mut [f64]), &'static str);
    let cases: [Case; 5] = [
        ("focal 0", |r| r[14] = 0.0, "focal length"),
        ("negative focal", |r| r[14] = -40.0, "focal length"),
        ("far before near", |r| (r[15], r[16]) = (5.0, 1.0), "depth bounds near 5 .. far 1"),
        ("near behind the camera", |r| r[15] = -1.0, "need 0 < near < far"),
        ("zero rotation", |r| [0, 1, 2, 5, 6, 7, 10, 11, 12].iter().for_each(|&k| r[k] = 0.0), "not orthonormal"),
    ];
    for (what, change, needle) in cases {
        let bad = dir.join(what.replace(' ', "-"));
        tiny_llff(&bad, |i, r| {
            if i == 1 {
                change(r)
            }
        });
        let e = load(&bad, Split::Train).expect_err(what).to_string();
        assert!(e.contains(needle) && e.contains("b.png"), "{what}: {e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A small COLMAP model in both formats under `dir/colmap`, for the fuzz test.
fn colmap_fuzz_model(dir: &Path) -> PathBuf {
    use nerf_data::formats::colmap::model::{CameraModel, ColmapCamera, ColmapImage, ColmapModel, ColmapPoint};
    let camera = |id: u32, name: &str, params: Vec<f64>| ColmapCamera {
        id,
        model: CameraModel::from_name(name).expect("model"),
        width: 64,
        height: 48,
        params,
    };
    let mut model = ColmapModel::default();
    model.cameras.insert(1, camera(1, "PINHOLE", vec![50.0, 50.0, 32.0, 24.0]));
    model.cameras.insert(2, camera(2, "OPENCV", vec![50.0, 51.0, 32.0, 24.0, 0.1, -0.01, 0.001, 0.002]));
    for id in 1..=3u32 {
        model.images.push(ColmapImage {
            id,
            qvec: [1.0, 0.0, 0.1 * f64::from(id), 0.0],
            tvec: [0.0, 0.0, 4.0],
            camera_id: 1 + id % 2,
            name: format!("im {id}.png"),
            points2d: vec![([10.5, 20.25], 1), ([30.0, 5.0], -1), ([3.0, 4.0], 2)],
        });
    }
    for id in 1..=2u64 {
        model.points.push(ColmapPoint {
            id,
            xyz: [0.1, 0.2, 0.3],
            rgb: [1, 2, 3],
            error: 0.5,
            track: vec![(1, 0), (2, 2)],
        });
    }
    let out = dir.join("colmap");
    write_model(&model, &out, true).expect("binary");
    write_model(&model, &out, false).expect("text");
    assert_eq!(read_model(&ModelFiles { dir: out.clone(), binary: true }).expect("binary"), model);
    assert_eq!(read_model(&ModelFiles { dir: out.clone(), binary: false }).expect("text"), model);
    out
}

/// Property test over the parsers: mutated and truncated `transforms_train.json`,
/// `poses_bounds.npy` and COLMAP model bytes (binary and text; fixed seed, 400 cases each,
/// bounded time) give `Ok` or a typed error, never a panic.
#[test]
fn parsers_never_panic_on_mutated_input() {
    let dir = scratch("fuzz");
    tiny_blender(
        &dir,
        &format!(
            "{{\"file_path\": \"./train/a\", \"transform_matrix\": {EYE}}}, \
             {{\"file_path\": \"train/b.png\", \"transform_matrix\": {EYE}}}"
        ),
    );
    let json = std::fs::read(dir.join("transforms_train.json")).expect("json");
    // A COLMAP model with two cameras, three images (keypoints) and two points, binary and text.
    let colmap = colmap_fuzz_model(&dir);
    let colmap_files: Vec<(PathBuf, Vec<u8>)> =
        ["cameras.bin", "images.bin", "points3D.bin", "images.txt", "cameras.txt"]
            .iter()
            .map(|n| (colmap.join(n), std::fs::read(colmap.join(n)).expect("colmap file")))
            .collect();
    let npy = npy_bytes(&[3, 17], &(0..51).map(f64::from).collect::<Vec<_>>());
    let mut rng = Rng::new(2026, 0);
    let mutate = |bytes: &[u8], rng: &mut Rng| -> Vec<u8> {
        let mut b = bytes.to_vec();
        match rng.below(3) {
            0 => b.truncate(rng.below(b.len() + 1)),
            1 => {
                for _ in 0..1 + rng.below(4) {
                    let i = rng.below(b.len());
                    b[i] = b"{}[],:\"0123456789.-eE nN\x00\xff"[rng.below(26)];
                }
            }
            _ => {
                let i = rng.below(b.len());
                let j = rng.below(b.len());
                let chunk = b[i.min(j)..i.max(j)].to_vec();
                b.splice(i..i, chunk);
            }
        }
        b
    };
    let started = std::time::Instant::now();
    let (mut oks, mut errs) = (0, 0);
    let (mut colmap_oks, mut colmap_errs) = (0, 0);
    for _ in 0..400 {
        std::fs::write(dir.join("transforms_train.json"), mutate(&json, &mut rng)).expect("write");
        let r = std::panic::catch_unwind(|| {
            load_blender(&dir, Split::Train, &DataSection::default()).map(|s| s.frames.len())
        });
        match r.expect("load_blender panicked on mutated JSON") {
            Ok(_) => oks += 1,
            Err(_) => errs += 1,
        }
        let bytes = mutate(&npy, &mut rng);
        let r = std::panic::catch_unwind(|| nerf_data::parse_npy(&bytes, Path::new("fuzz.npy")).map(|a| a.data.len()));
        assert!(r.is_ok(), "parse_npy panicked");
        for (path, original) in &colmap_files {
            let bytes = mutate(original, &mut rng);
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            let r = std::panic::catch_unwind(|| match name {
                "cameras.bin" => colmap::binary::parse_cameras(&bytes, path).map(|v| v.len()),
                "images.bin" => colmap::binary::parse_images(&bytes, path).map(|v| v.len()),
                "points3D.bin" => colmap::binary::parse_points(&bytes, path).map(|v| v.len()),
                "images.txt" => colmap::text::parse_images(&String::from_utf8_lossy(&bytes), path).map(|v| v.len()),
                _ => colmap::text::parse_cameras(&String::from_utf8_lossy(&bytes), path).map(|v| v.len()),
            });
            match r {
                Ok(Ok(_)) => colmap_oks += 1,
                Ok(Err(_)) => colmap_errs += 1,
                Err(_) => panic!("the COLMAP reader panicked on a mutated {name}"),
            }
        }
    }
    assert!(colmap_oks > 0 && colmap_errs > 0, "COLMAP mutations: {colmap_oks} ok, {colmap_errs} err");
    assert!(oks > 0 && errs > 0, "mutations should both keep and break the file: {oks} ok, {errs} err");
    assert!(started.elapsed().as_secs() < 60);
    std::fs::remove_dir_all(&dir).ok();
}
