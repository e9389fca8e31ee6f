//! COLMAP models: the reader in both formats against scenes whose poses are known (lego_100 and
//! fern, written as COLMAP models here because no COLMAP capture is shipped), the axis
//! conventions pinned by reprojecting points into their recorded keypoints, intrinsics scaled
//! to smaller images, normalisation, the wild transform on a capture, and the typed errors.

use std::path::{Path, PathBuf};

use nerf_data::formats::blender::load_blender;
use nerf_data::formats::colmap::model::{CameraModel, ColmapModel};
use nerf_data::formats::colmap::{find_model, read_model, write_model};
use nerf_data::formats::llff::load_llff;
use nerf_data::{Camera, ColmapOptions, DataKind, DataSection, Split, detect_kind, load_split};
use nerf_tests::colmap_writer::{add_points, blender_frames, colmap_model, colmap_name};
use nerf_tests::shared_data;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nerf-colmap-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

fn colmap_data(path: &Path, images: &Path, normalize: bool) -> DataSection {
    DataSection {
        kind: DataKind::Colmap,
        path: path.display().to_string(),
        colmap: ColmapOptions { sparse: String::new(), images: images.display().to_string(), normalize },
        ..DataSection::default()
    }
}

fn both_splits(data: &DataSection) -> Vec<nerf_data::Frame> {
    let mut frames = load_split(data, Split::Train).expect("train").frames;
    frames.extend(load_split(data, Split::Val).expect("val").frames);
    frames.sort_by(|a, b| a.name.cmp(&b.name));
    frames
}

fn close(a: [f32; 3], b: [f32; 3], tol: f32) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
}

fn unit(v: [f32; 3]) -> [f32; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    v.map(|x| x / n)
}

/// The Blender scene's frames as `(COLMAP image name, camera)`, train then val.
fn lego_frames(root: &Path) -> Vec<(String, Camera)> {
    blender_frames(root).expect("lego")
}

/// Writes `model` as `<dir>/text/sparse/0` and `<dir>/binary/sparse/0`; returns the two roots.
fn write_both(model: &ColmapModel, dir: &Path) -> (PathBuf, PathBuf) {
    let (text, binary) = (dir.join("text"), dir.join("binary"));
    write_model(model, &text.join("sparse/0"), false).expect("write text");
    write_model(model, &binary.join("sparse/0"), true).expect("write binary");
    (text, binary)
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn lego_written_as_colmap_loads_back_to_the_blender_cameras_in_both_formats() {
    let root = shared_data("lego_written_as_colmap", "nerf_synthetic/lego_100");
    let dir = scratch("lego");
    let frames = lego_frames(&root);
    let model = colmap_model(&frames, &[]);
    assert_eq!(model.cameras.len(), 1, "one shared camera");
    let (text, binary) = write_both(&model, &dir);
    assert_eq!(detect_kind(&text).expect("layout"), DataKind::Colmap);
    assert_eq!(read_model(&find_model(&text, "").expect("text")).expect("text"), model);
    assert_eq!(read_model(&find_model(&binary, "").expect("binary")).expect("binary"), model);

    // Kept in COLMAP's coordinates: the very cameras the Blender loader makes.
    let kept = both_splits(&colmap_data(&text, &root, false));
    assert_eq!(kept, both_splits(&colmap_data(&binary, &root, false)), "text and binary load the same frames");
    assert_eq!(kept.len(), frames.len());
    for f in &kept {
        let (_, want) = frames.iter().find(|(n, _)| *n == f.name).expect("a lego frame");
        let c = &f.camera;
        assert!((c.fx - want.fx).abs() < 1e-3 && (c.cx - want.cx).abs() < 1e-4, "{}", f.name);
        for r in 0..3 {
            for k in 0..4 {
                assert!((c.c2w[r][k] - want.c2w[r][k]).abs() < 1e-5, "{}: c2w[{r}][{k}]", f.name);
            }
        }
    }
    // Every 8th image by name is held out.
    let val = load_split(&colmap_data(&text, &root, false), Split::Val).expect("val");
    let mut names: Vec<&String> = frames.iter().map(|(n, _)| n).collect();
    names.sort();
    let held: Vec<&String> = names.iter().step_by(8).copied().collect();
    assert_eq!(val.frames.iter().map(|f| &f.name).collect::<Vec<_>>(), held);

    // Normalised: the same rays, in a world whose origin is the point the cameras look at (the
    // lego's origin), up is +z, and the framed region, about Blender's ±1.5 box, is [−1, 1]³.
    let data = colmap_data(&text, &root, true);
    let train = load_split(&data, Split::Train).expect("train");
    let to = train.to_source;
    assert!(close(to.apply([0.0; 3]), [0.0; 3], 1e-3), "centre {:?}", to.apply([0.0; 3]));
    assert!((to.scale - 1.45).abs() < 0.03, "radius {}", to.scale);
    assert_eq!(train.scene_box, nerf_data::Aabb::cube(1.0));
    let z = [0, 1, 2].map(|i| to.rotation[i][2]);
    // The mean up of lego's cameras is 3° off +z (they are not spread evenly around it).
    assert!(z[2] > 0.995, "up {z:?}");
    for f in &train.frames {
        let (_, want) = frames.iter().find(|(n, _)| *n == f.name).expect("a lego frame");
        for (row, col) in [(0, 0), (50, 50), (99, 13)] {
            let (o, d) = f.camera.pixel_ray(row, col);
            let (wo, wd) = want.pixel_ray(row, col);
            let (so, sd) = (to.apply(o), to.apply([o[0] + d[0], o[1] + d[1], o[2] + d[2]]));
            assert!(close(so, wo, 1e-4), "{}: origin {so:?} vs {wo:?}", f.name);
            assert!(close(unit([sd[0] - so[0], sd[1] - so[1], sd[2] - so[2]]), unit(wd), 1e-5), "{}", f.name);
        }
    }
    // The box holds what the cameras see, so depths from the nearest to the farthest face.
    // The lego's cameras are 4.03 from the origin, 2.78 box half-sizes: 2.78 ∓ √3.
    assert!((train.near - 1.05).abs() < 0.05 && (train.far - 4.51).abs() < 0.05, "{} {}", train.near, train.far);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn fern_written_as_colmap_loads_back_to_the_llff_cameras() {
    let root = shared_data("fern_written_as_colmap", "nerf_llff_data/fern");
    let dir = scratch("fern");
    let llff = DataSection { kind: DataKind::Llff, ndc: false, holdout_every: 1000, ..DataSection::default() };
    let scene = load_llff(&root, Split::Train, &llff).expect("fern");
    let to = scene.to_source;
    // The cameras in poses_bounds.npy's own frame: the loader's recentring undone.
    let source = |c: &Camera| {
        let mut s = c.clone();
        let centre = to.apply(c.centre());
        for r in 0..3 {
            for k in 0..3 {
                s.c2w[r][k] = (0..3).map(|m| to.rotation[r][m] * c.c2w[m][k]).sum();
            }
            s.c2w[r][3] = centre[r];
        }
        s
    };
    let frames: Vec<(String, Camera)> = scene.frames.iter().map(|f| (f.name.clone(), source(&f.camera))).collect();
    let (text, binary) = write_both(&colmap_model(&frames, &[]), &dir);
    // The LLFF loader names frames `images_8/…`, relative to the scene folder.
    let images = root.clone();
    let kept = both_splits(&DataSection { holdout_every: 1000, ..colmap_data(&text, &images, false) });
    assert_eq!(kept, both_splits(&DataSection { holdout_every: 1000, ..colmap_data(&binary, &images, false) }));
    assert_eq!(kept.len(), frames.len());
    for (f, (name, want)) in kept.iter().zip(&frames) {
        assert_eq!(&f.name, name);
        assert_eq!(f.image, scene.frames.iter().find(|g| &g.name == name).expect("frame").image);
        for row in 0..3 {
            for k in 0..4 {
                let tol = if k == 3 { 1e-4 * to.scale.max(1.0) } else { 1e-5 };
                assert!((f.camera.c2w[row][k] - want.c2w[row][k]).abs() < tol, "{name}: c2w[{row}][{k}]");
            }
        }
    }
    // Normalised: fern's axes converge a little (by 6°), at a point that must lie within the
    // depth bounds poses_bounds.npy gives the first image.
    let data = DataSection { holdout_every: 1000, ..colmap_data(&text, &images, true) };
    let normalised = load_split(&data, Split::Train).expect("normalised");
    let centre = normalised.to_source.apply([0.0; 3]);
    let first = &frames[0].1;
    let (_, _, depth) = first.project(centre).expect("the framed point is in front of the first camera");
    let bounds = (scene.near * to.scale / 0.9, scene.far * to.scale);
    assert!(depth > bounds.0 && depth < bounds.1, "depth {depth} outside {bounds:?}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A hand-written text model: two 64×48 PINHOLE views of two points, their keypoints computed
/// by hand from COLMAP's convention (`x_cam = R(q)·X + t`, `u = fx·x/z + cx`, pixel centres at
/// +0.5). Image 1 is the identity pose 4 in front of the origin; image 2 is turned a quarter
/// about y, `q = (cos 45°, 0, sin 45°, 0)`, with the same `t`.
const CAMERAS_TXT: &str = "# Camera list\n1 PINHOLE 64 48 50 50 32 24\n";
const IMAGES_TXT: &str = "# Image list\n\
    1 1 0 0 0 0 0 4 1 a.png\n44.5 30.25 7 27 21.5 8\n\
    2 0.7071067811865476 0 0.7071067811865476 0 0 0 4 1 b.png\n32 32.333333 7 43.111111 21.222222 8\n";
const POINTS_TXT: &str = "7 1 0.5 0 255 0 0 0.1 1 0 2 0\n8 -0.5 -0.25 1 0 255 0 0.1 1 1 2 1\n";

fn hand_model(dir: &Path, image_size: (u32, u32)) {
    std::fs::create_dir_all(dir.join("images")).expect("images");
    for (name, body) in [("cameras.txt", CAMERAS_TXT), ("images.txt", IMAGES_TXT), ("points3D.txt", POINTS_TXT)] {
        std::fs::write(dir.join(name), body).expect("write");
    }
    for name in ["a.png", "b.png"] {
        image::RgbImage::from_pixel(image_size.0, image_size.1, image::Rgb([90, 60, 30]))
            .save(dir.join("images").join(name))
            .expect("png");
    }
}

#[test]
fn points_reproject_into_their_recorded_keypoints() {
    let dir = scratch("hand");
    hand_model(&dir, (64, 48));
    let model = read_model(&find_model(&dir, "").expect("model")).expect("read");
    for normalize in [false, true] {
        let data = DataSection { holdout_every: 1000, ..colmap_data(&dir, Path::new("images"), normalize) };
        let scene = load_split(&data, Split::Train).expect("scene");
        let frames = both_splits(&data);
        assert_eq!(frames.len(), 2);
        for (im, frame) in model.images.iter().zip(&frames) {
            assert_eq!(im.name, frame.name);
            for ([u, v], id) in &im.points2d {
                let k = model.points.iter().position(|p| p.id as i64 == *id).expect("point");
                let x = if normalize { scene.points[k] } else { model.points[k].xyz.map(|c| c as f32) };
                let (pu, pv, _) = frame.camera.project(x).expect("in front");
                assert!(
                    (f64::from(pu) - u).abs() < 1e-3 && (f64::from(pv) - v).abs() < 1e-3,
                    "normalize {normalize}: point {id} in {}: ({pu}, {pv}) vs ({u}, {v})",
                    im.name
                );
                // And the pixel's ray passes through the point.
                let (o, d) = frame.camera.ray_at(*u as f32, *v as f32);
                let t = (0..3).map(|a| (x[a] - o[a]) * d[a]).sum::<f32>() / (0..3).map(|a| d[a] * d[a]).sum::<f32>();
                assert!(close([0, 1, 2].map(|a| o[a] + t * d[a]), x, 1e-4), "ray of {id} in {}", im.name);
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn distorted_cameras_reproject_the_written_keypoints_in_every_supported_model() {
    let root = shared_data("distorted_cameras_reproject", "nerf_synthetic/lego_100");
    let mut rng = nerf_data::Rng::new(17, 0);
    let points: Vec<[f64; 3]> = (0..300).map(|_| [0, 1, 2].map(|_| rng.uniform() * 2.0 - 1.0)).collect();
    let frames: Vec<(String, Camera)> = lego_frames(&root).into_iter().step_by(10).collect();
    for (model_name, params) in [
        ("SIMPLE_PINHOLE", vec![138.9, 50.0, 50.0]),
        ("SIMPLE_RADIAL", vec![138.9, 50.0, 50.0, -0.08]),
        ("RADIAL", vec![138.9, 50.0, 50.0, 0.05, -0.02]),
        ("OPENCV", vec![139.5, 138.2, 49.3, 50.8, -0.06, 0.01, 0.002, -0.001]),
    ] {
        let mut model = colmap_model(&frames, &[]);
        let camera = model.cameras.get_mut(&1).expect("camera 1");
        camera.model = CameraModel::from_name(model_name).expect("model");
        camera.params = params;
        let poses: Vec<[[f32; 4]; 3]> = frames.iter().map(|(_, c)| c.c2w).collect();
        add_points(&mut model, &poses, &points);
        let dir = scratch(model_name);
        let (text, _) = write_both(&model, &dir);
        // The recorded keypoints, as the file holds them.
        let written = read_model(&find_model(&text, "").expect("model")).expect("read");
        let data = DataSection { holdout_every: 1000, ..colmap_data(&text, &root, false) };
        let frames = both_splits(&data);
        assert_eq!(frames.len(), written.images.len());
        let mut worst = 0.0f32;
        let mut count = 0;
        for f in &frames {
            let im = written.images.iter().find(|im| im.name == f.name).expect("the frame's image");
            for ([u, v], id) in &im.points2d {
                let x = written.points.iter().find(|p| p.id as i64 == *id).expect("point").xyz;
                // Unprojecting the keypoint (undistorted per pixel) gives a ray through the point.
                let (o, d) = f.camera.ray_at(*u as f32, *v as f32);
                let p = x.map(|c| c as f32);
                let s = (0..3).map(|a| (p[a] - o[a]) * d[a]).sum::<f32>() / (0..3).map(|a| d[a] * d[a]).sum::<f32>();
                let miss = (0..3).map(|a| (o[a] + s * d[a] - p[a]).powi(2)).sum::<f32>().sqrt();
                // In pixels at that depth (d has unit depth, so s is the depth).
                worst = worst.max(miss * f.camera.fx / s);
                count += 1;
            }
        }
        assert!(count > 500, "{model_name}: {count} keypoints");
        assert!(worst < 0.05, "{model_name}: a keypoint's ray misses its point by {worst} px");
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn images_smaller_than_the_camera_scale_its_intrinsics_and_other_aspects_are_refused() {
    let dir = scratch("half");
    hand_model(&dir, (32, 24));
    let data = DataSection { holdout_every: 1000, ..colmap_data(&dir, Path::new("images"), false) };
    let scene = load_split(&data, Split::Train).expect("half-size images");
    let c = &scene.frames[0].camera;
    assert_eq!((c.width, c.height, c.fx, c.fy, c.cx, c.cy), (32, 24, 25.0, 25.0, 16.0, 12.0));
    let dir2 = scratch("cropped");
    hand_model(&dir2, (32, 20));
    let data = DataSection { holdout_every: 1000, ..colmap_data(&dir2, Path::new("images"), false) };
    let e = load_split(&data, Split::Train).expect_err("cropped").to_string();
    assert!(e.contains("`b.png` is 32x20, but camera 1 is 64x48") && e.contains("aspect ratio"), "{e}");
    for d in [dir, dir2] {
        std::fs::remove_dir_all(&d).ok();
    }
}

#[test]
fn broken_models_are_named_errors() {
    let dir = scratch("broken");
    let data = |root: &Path| DataSection { holdout_every: 1000, ..colmap_data(root, Path::new("images"), true) };
    let load = |root: &Path| {
        let train = load_split(&data(root), Split::Train)?;
        Ok::<_, nerf_data::DataError>(train.frames.len() + load_split(&data(root), Split::Val)?.frames.len())
    };
    type Change = fn(&Path);
    let cases: [(&str, Change, &[&str]); 14] = [
        (
            "camera listed twice",
            |d| {
                std::fs::write(d.join("cameras.txt"), format!("{CAMERAS_TXT}1 PINHOLE 64 48 40 40 32 24\n")).expect("w")
            },
            &["cameras.txt", "camera 1 is listed twice"],
        ),
        (
            "unknown model",
            |d| std::fs::write(d.join("cameras.txt"), "1 PANORAMA 64 48 50\n").expect("w"),
            &["cameras.txt: line 1", "unknown camera model `PANORAMA`"],
        ),
        (
            "zero focal length",
            |d| std::fs::write(d.join("cameras.txt"), "1 PINHOLE 64 48 0 50 32 24\n").expect("w"),
            &["camera 1 (PINHOLE 64x48", "positive focal lengths"],
        ),
        ("missing image", |d| std::fs::remove_file(d.join("images/b.png")).expect("rm"), &["b.png (image id 2)"]),
        (
            "fisheye camera",
            |d| std::fs::write(d.join("cameras.txt"), "1 OPENCV_FISHEYE 64 48 50 50 32 24 0 0 0 0\n").expect("w"),
            &["camera 1", "OPENCV_FISHEYE", "only SIMPLE_PINHOLE"],
        ),
        (
            "no camera",
            |d| std::fs::write(d.join("cameras.txt"), "3 PINHOLE 64 48 50 50 32 24\n").expect("w"),
            &["image 1 `a.png` uses camera 1", "cameras.txt does not list"],
        ),
        (
            "malformed line",
            |d| {
                std::fs::write(d.join("images.txt"), IMAGES_TXT.replace("0.7071067811865476 0 0", "0.70x 0 0"))
                    .expect("w")
            },
            &["images.txt: line 4", "quaternion entry `0.70x`"],
        ),
        (
            "one image",
            |d| {
                std::fs::write(d.join("images.txt"), IMAGES_TXT.lines().take(3).collect::<Vec<_>>().join("\n"))
                    .expect("w")
            },
            &["1 registered image(s)", "at least 2"],
        ),
        (
            "wrong parameter count",
            |d| std::fs::write(d.join("cameras.txt"), "1 PINHOLE 64 48 50 50 32\n").expect("w"),
            &["cameras.txt: line 1", "PINHOLE takes 4 parameters, the line has 3"],
        ),
        ("no model", |d| std::fs::remove_file(d.join("cameras.txt")).expect("rm"), &["no COLMAP model"]),
        (
            "a camera 2^64 - 1 px wide",
            |d| std::fs::write(d.join("cameras.txt"), "1 PINHOLE 18446744073709551615 48 50 50 32 24\n").expect("w"),
            &["cameras.txt", "camera 1 (used by image 1 `a.png`) is 18446744073709551615x48 px", "larger than"],
        ),
        (
            "an OPENCV distortion of 1e6",
            |d| std::fs::write(d.join("cameras.txt"), "1 OPENCV 64 48 50 50 32 24 1e6 0 0 0\n").expect("w"),
            &["camera 1 (used by image 1 `a.png`): distortion k1 = 1000000", "is not a lens's"],
        ),
        (
            "an image listed twice",
            |d| {
                let twice = IMAGES_TXT.replace("2 0.7071067811865476", "1 0.7071067811865476");
                std::fs::write(d.join("images.txt"), twice).expect("w")
            },
            &["images.txt", "image 1 is listed twice"],
        ),
        (
            "two images of one name",
            |d| std::fs::write(d.join("images.txt"), IMAGES_TXT.replace("b.png", "a.png")).expect("w"),
            &["images.txt", "image 2 `a.png`: another image has the same name"],
        ),
    ];
    for (what, change, needles) in cases {
        let d = dir.join(what.replace(' ', "-"));
        hand_model(&d, (64, 48));
        change(&d);
        let e = load(&d).expect_err(what).to_string();
        assert!(needles.iter().all(|n| e.contains(n)), "{what}: {e}");
    }
    // A quaternion scaled by 1e200 is the rotation it names (a quarter turn for image 2), not
    // the identity its overflowing norm used to make of it.
    let scaled = dir.join("scaled-quaternion");
    hand_model(&scaled, (64, 48));
    let reference = both_splits(&data(&scaled));
    let huge = IMAGES_TXT
        .replace("2 0.7071067811865476 0 0.7071067811865476 0", "2 7.071067811865476e199 0 7.071067811865476e199 0");
    std::fs::write(scaled.join("images.txt"), huge).expect("w");
    let frames = both_splits(&data(&scaled));
    assert_eq!(frames.len(), reference.len());
    for (a, b) in frames.iter().zip(&reference) {
        for (x, y) in a.camera.c2w.iter().flatten().zip(b.camera.c2w.iter().flatten()) {
            assert!((x - y).abs() < 1e-5, "{}: {:?} against {:?}", a.name, a.camera.c2w, b.camera.c2w);
        }
    }
    // A truncated images.bin names the file and the byte where it ran out.
    let d = dir.join("truncated");
    hand_model(&d, (64, 48));
    let model = read_model(&find_model(&d, "").expect("model")).expect("read");
    let bin = d.join("bin");
    write_model(&model, &bin, true).expect("binary");
    std::fs::rename(d.join("images"), bin.join("images")).expect("move images");
    let bytes = std::fs::read(bin.join("images.bin")).expect("read");
    assert_eq!(load(&bin).expect("the binary copy loads"), 2);
    std::fs::write(bin.join("images.bin"), &bytes[..bytes.len() - 5]).expect("truncate");
    let e = load(&bin).expect_err("truncated").to_string();
    // The last image's keypoint count (2 keypoints of 24 bytes follow it) is where it fails:
    // the count is checked against the bytes left before anything is read.
    let offset = bytes.len() - 2 * 24 - 8;
    assert!(e.contains(&format!("images.bin: byte {offset}: truncated: a keypoint count is 2")), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn a_wild_copy_of_a_capture_gets_a_latent_slot_per_training_image() {
    let root = shared_data("a_wild_copy_of_a_capture", "nerf_synthetic/lego_100");
    let dir = scratch("wild");
    let (text, _) = write_both(&colmap_model(&lego_frames(&root), &[]), &dir);
    let plain = colmap_data(&text, &root, true);
    let mut wild = plain.clone();
    wild.wild.enabled = true;
    let (a, b) = (load_split(&plain, Split::Train).expect("plain"), load_split(&wild, Split::Train).expect("wild"));
    assert_eq!(a.frames.len(), b.frames.len());
    let changed = a.frames.iter().zip(&b.frames).filter(|(x, y)| x.image != y.image).count();
    assert!(changed * 10 > a.frames.len() * 9, "{changed} of {} training images changed", a.frames.len());
    // Held-out images are never made wild (the left-half protocol scores them as they are).
    assert_eq!(load_split(&plain, Split::Val).expect("val"), load_split(&wild, Split::Val).expect("wild val"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn parallel_cameras_without_points_warn_that_the_depth_is_a_guess() {
    let dir = scratch("parallel");
    hand_model(&dir, (64, 48));
    std::fs::write(dir.join("images.txt"), "1 1 0 0 0 0 0 4 1 a.png\n\n2 1 0 0 0 -1 0 4 1 b.png\n\n").expect("w");
    std::fs::remove_file(dir.join("points3D.txt")).expect("rm");
    let data = DataSection { holdout_every: 1000, ..colmap_data(&dir, Path::new("images"), true) };
    let scene = load_split(&data, Split::Train).expect("parallel cameras");
    assert!(scene.warnings.iter().any(|w| w.contains("depth is a guess")), "{:?}", scene.warnings);
    assert!(scene.points.is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn outward_cameras_without_points_are_refused_saying_what_is_missing() {
    // Two cameras at one spot looking opposite ways (COLMAP's +z, and turned 180° about y):
    // no common focus, and no sparse point to say how far the scene is.
    let dir = scratch("outward");
    hand_model(&dir, (64, 48));
    std::fs::write(dir.join("images.txt"), "1 1 0 0 0 0 0 0 1 a.png\n\n2 0 0 1 0 0 0 0 1 b.png\n\n").expect("w");
    std::fs::remove_file(dir.join("points3D.txt")).expect("rm");
    let data = DataSection { holdout_every: 1000, ..colmap_data(&dir, Path::new("images"), true) };
    let e = load_split(&data, Split::Train).expect_err("nothing to frame");
    let text = e.to_string();
    assert!(
        text.contains("images.txt") && text.contains("look outward") && text.contains("no sparse points"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Fits ngp on `train` and scores `val` (8 images) with the lego-ngp preset, `steps` steps.
fn ngp_fit_psnr(train: &nerf_data::SceneSplit, val: &nerf_data::SceneSplit, steps: usize) -> f64 {
    use nerf_core::train::{SceneEvent, fit_scene};
    let sets = [
        format!("train.steps={steps}"),
        "train.max_seconds=0".into(),
        "eval.every=0".into(),
        "eval.val_images=8".into(),
    ];
    let config = nerf_core::config::load_config(&nerf_tests::repo_root().join("configs/lego-ngp.toml"), &sets)
        .expect("preset")
        .config;
    let device = burn::prelude::Device::flex();
    let fit = fit_scene(&config, train, Some(val), &device, None, &mut |_: SceneEvent<'_>| {
        std::ops::ControlFlow::Continue(())
    })
    .expect("fit");
    fit.final_psnr
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn a_fit_of_lego_written_as_colmap_scores_as_the_blender_loader_does() {
    let root = shared_data("a_fit_of_lego_written_as_colmap", "nerf_synthetic/lego_100");
    let dir = scratch("fit");
    let (text, _) = write_both(&colmap_model(&lego_frames(&root), &[]), &dir);
    let data = DataSection { downscale: 2, ..colmap_data(&text, &root, true) };
    let (train, val) = (load_split(&data, Split::Train).expect("train"), load_split(&data, Split::Val).expect("val"));
    // The same frames through the Blender loader, in Blender's world and box.
    let blender = DataSection { downscale: 2, ..DataSection::default() };
    let mut all = load_blender(&root, Split::Train, &blender).expect("lego train");
    all.frames.extend(load_blender(&root, Split::Val, &blender).expect("lego val").frames);
    let pick = |names: &[nerf_data::Frame]| {
        let mut s = all.clone();
        s.frames = names
            .iter()
            .map(|f| all.frames.iter().find(|g| colmap_name(&g.name) == f.name).cloned())
            .collect::<Option<_>>()
            .expect("every COLMAP frame is a Blender frame");
        s
    };
    let (b_train, b_val) = (pick(&train.frames), pick(&val.frames));
    let steps = 150;
    let colmap = ngp_fit_psnr(&train, &val, steps);
    let blender = ngp_fit_psnr(&b_train, &b_val, steps);
    eprintln!("lego_100 at 50², ngp, {steps} steps, 8 held-out views: COLMAP {colmap:.2} dB, Blender {blender:.2} dB");
    // Measured (seed 0, flex, 2-core Xeon): COLMAP 25.52 dB, Blender 26.17 dB, 39 s per fit; an
    // all-white guess scores 9.5 dB on lego.
    assert!(blender > 15.0 && colmap > 15.0, "both fit: COLMAP {colmap}, Blender {blender}");
    assert!((colmap - blender).abs() < 1.0, "COLMAP {colmap} dB against Blender {blender} dB");
    std::fs::remove_dir_all(&dir).ok();
}
