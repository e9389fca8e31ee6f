//! `nerf-cli process` with the real COLMAP and ffmpeg (Debian's packages; `.ci/run` installs
//! them): fern's 20 photos are posed as LLFF's `poses_bounds.npy` poses them (after a
//! similarity transform), a photo of another scene is named unregistered, a video goes
//! through, and bad input gets a clear error that names the item, keeps COLMAP's log and leaves
//! no capture behind.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::{cli, configs, ok, s};
use nerf_data::alignment::{align_points, mat_mul, rotation_angle_deg};
use nerf_data::formats::colmap::{ModelFiles, camera_to_world, read_model};

fn scratch(name: &str) -> PathBuf {
    common::scratch("process", name)
}

fn data() -> PathBuf {
    configs().join("../../shared/data")
}

fn fern_images() -> PathBuf {
    data().join("nerf_llff_data/fern/images_8")
}

/// The last line of stderr, which must be the error, naming `needle`; nothing at `out`.
fn assert_fails(o: &Output, out: &Path, needle: &str) -> String {
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "expected failure: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let last = stderr.lines().rfind(|l| !l.trim().is_empty()).unwrap_or_default().to_string();
    assert!(last.starts_with("error: ") && last.contains(needle), "error should mention {needle:?}:\n{stderr}");
    assert!(!out.exists(), "a failed run left {}", out.display());
    let parent = out.parent().expect("parent");
    let staged = format!(".{}.partial", out.file_name().expect("name").to_string_lossy());
    assert!(!parent.join(staged).exists(), "a failed run left its staging folder");
    last
}

fn process(args: &[&str]) -> Output {
    let mut all = vec!["process"];
    all.extend_from_slice(args);
    cli(&all)
}

fn report(capture: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(capture.join("process.json")).expect("process.json")).expect("json")
}

/// Median of `v`.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// LLFF's camera-to-world poses in OpenCV axes (columns right, down, forward) and centres:
/// `poses_bounds.npy` rows hold a 3×5 matrix whose first three columns are down, right, back.
fn llff_poses(path: &Path) -> Vec<([[f64; 3]; 3], [f64; 3])> {
    let npy = nerf_data::read_npy(path).expect("poses_bounds.npy");
    npy.data
        .chunks_exact(17)
        .map(|row| {
            let m = |i: usize, j: usize| row[i * 5 + j];
            let r = [0, 1, 2].map(|i| [m(i, 1), m(i, 0), -m(i, 2)]);
            (r, [m(0, 3), m(1, 3), m(2, 3)])
        })
        .collect()
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
#[cfg_attr(nerf_no_colmap, ignore = "colmap or ffmpeg is not installed")]
fn fern_is_posed_as_llff_poses_it_and_the_capture_preset_fits_it() {
    let dir = scratch("fern");
    let cap = dir.join("fern");
    let out = process(&["--images", s(&fern_images()), "--out", s(&cap), "--downscale", "2"]);
    let stdout = ok(&out);
    assert!(stdout.contains("20 of 20 images registered"), "{stdout}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    for stage in ["inputs done", "features done", "matching done", "mapping done", "downscale done", "check done"] {
        assert!(stderr.contains(stage), "no {stage:?} line: {stderr}");
    }
    let r = report(&cap);
    assert_eq!((r["registered"].as_u64(), r["matcher"].as_str()), (Some(20), Some("exhaustive")));
    assert_eq!(r["unregistered"].as_array().map(Vec::len), Some(0));
    assert!(cap.join("colmap.log").is_file() && cap.join("images_2/image000.png").is_file());
    let half = image::image_dimensions(cap.join("images_2/image000.png")).expect("downscaled");
    assert_eq!(half, (252, 189));

    // The poses agree with LLFF's (COLMAP on the full-size photos) after a similarity.
    let model = read_model(&ModelFiles::at(&cap.join("sparse/0")).expect("model")).expect("read");
    let llff = llff_poses(&data().join("nerf_llff_data/fern/poses_bounds.npy"));
    let mut images = model.images.clone();
    images.sort_by(|a, b| a.name.cmp(&b.name));
    assert_eq!(images.len(), llff.len());
    let ours: Vec<([[f64; 3]; 3], [f64; 3])> = images
        .iter()
        .map(|im| {
            let m = camera_to_world(im);
            ([0, 1, 2].map(|i| [m[i][0], m[i][1], m[i][2]]), [m[0][3], m[1][3], m[2][3]])
        })
        .collect();
    let from: Vec<[f64; 3]> = ours.iter().map(|p| p.1).collect();
    let to: Vec<[f64; 3]> = llff.iter().map(|p| p.1).collect();
    let sim = align_points(&from, &to).expect("alignment");
    // The cameras' spread in LLFF's frame: the scale the centre errors are a fraction of.
    let mean: [f64; 3] = std::array::from_fn(|a| to.iter().map(|c| c[a]).sum::<f64>() / to.len() as f64);
    let spread = median(to.iter().map(|c| (0..3).map(|a| (c[a] - mean[a]).powi(2)).sum::<f64>().sqrt()).collect());
    let centre_err = median(
        from.iter()
            .zip(&to)
            .map(|(a, b)| {
                let p = sim.apply(*a);
                (0..3).map(|k| (p[k] - b[k]).powi(2)).sum::<f64>().sqrt() / spread
            })
            .collect(),
    );
    let rot_err =
        median(ours.iter().zip(&llff).map(|(a, b)| rotation_angle_deg(mat_mul(sim.rotation, a.0), b.0)).collect());
    eprintln!(
        "fern vs poses_bounds.npy: median rotation error {rot_err:.3}°, centre error {centre_err:.4} of the spread"
    );
    // Measured here (SIMPLE_RADIAL, 1/8 size against COLMAP on the full-size photos): 0.34°
    // and 0.010 of the spread; OPENCV: 0.58–0.64° and 0.013 (docs/capture.md).
    assert!(rot_err < 1.0, "median rotation error {rot_err}°");
    assert!(centre_err < 0.03, "median centre error {centre_err} of the camera spread");

    // configs/colmap-ngp.toml fits the capture unchanged.
    let run = dir.join("run");
    ok(&cli(&[
        "fit",
        "--config",
        s(&configs().join("colmap-ngp.toml")),
        "--set",
        &format!("data.path=\"{}\"", s(&cap)),
        "--set",
        "train.steps=10",
        "--set",
        "eval.every=0",
        "--set",
        "eval.val_images=1",
        "--set",
        "data.downscale=4",
        "--out",
        s(&run),
        "--quiet",
    ]));
    assert!(run.join("summary.json").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
#[cfg_attr(nerf_no_colmap, ignore = "colmap or ffmpeg is not installed")]
fn a_photo_of_another_scene_is_named_unregistered() {
    let dir = scratch("unrelated");
    let photos = dir.join("photos");
    std::fs::create_dir_all(&photos).expect("photos");
    for i in 0..8 {
        let name = format!("image{i:03}.png");
        std::fs::copy(fern_images().join(&name), photos.join(&name)).expect("copy");
    }
    std::fs::copy(data().join("nerf_synthetic/lego_400/val/r_0.png"), photos.join("zz_lego.png")).expect("copy");
    let cap = dir.join("cap");
    // Two sizes: one camera per image (with a shared camera that is refused, naming the photo).
    let shared = process(&["--images", s(&photos), "--out", s(&cap)]);
    assert_fails(&shared, &cap, "zz_lego.png is 400×400 but image000.png is 504×378");
    let stdout = ok(&process(&["--images", s(&photos), "--out", s(&cap), "--camera", "per-image"]));
    assert!(stdout.contains("8 of 9 images registered"), "{stdout}");
    let r = report(&cap);
    assert_eq!(r["unregistered"], serde_json::json!(["zz_lego.png"]));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
#[cfg_attr(nerf_no_colmap, ignore = "colmap or ffmpeg is not installed")]
fn a_video_goes_through_and_one_colmap_cannot_pose_is_a_clear_error() {
    let dir = scratch("video");
    let encode = |pattern: &Path, out: &Path| {
        let o = std::process::Command::new("ffmpeg")
            .args(["-nostdin", "-v", "error", "-framerate", "5", "-i", s(pattern), "-vf", "format=yuv420p", s(out)])
            .output()
            .expect("ffmpeg runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    // fern's 20 photos (taken in one sweep) as a video: sequential matching poses every frame.
    let fern = dir.join("fern.mp4");
    encode(&fern_images().join("image%03d.png"), &fern);
    let cap = dir.join("fern-cap");
    let stdout = ok(&process(&["--video", s(&fern), "--frames", "20", "--out", s(&cap)]));
    let r = report(&cap);
    assert_eq!((r["images"].as_u64(), r["matcher"].as_str()), (Some(20), Some("sequential")));
    assert!(r["registered"].as_u64().unwrap_or(0) >= 18, "{stdout}");
    assert!(cap.join("images/frame_00001.png").is_file() && cap.join("images/frame_00020.png").is_file());

    // lego_100's frames as a video: 40 of its 100 frames are kept, but 100-pixel renders of
    // a synthetic object from scattered viewpoints give SIFT too little to start a model.
    let lego = dir.join("lego.mp4");
    encode(&data().join("nerf_synthetic/lego_100/train/r_%d.png"), &lego);
    let cap = dir.join("lego-cap");
    let o = process(&["--video", s(&lego), "--frames", "40", "--out", s(&cap)]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("frames done") && stderr.contains("40 frames kept of 100"), "{stderr}");
    let last = assert_fails(&o, &cap, "COLMAP registered no images into a model");
    assert!(last.contains("lego-cap.colmap.log"), "{last}");
    let log = std::fs::read_to_string(dir.join("lego-cap.colmap.log")).expect("log kept");
    assert!(log.contains("==== mapping") && log.contains("==== frames (decode)"));

    // A file ffmpeg cannot read.
    let bad = dir.join("bad.mp4");
    std::fs::write(&bad, b"not a video at all").expect("write");
    let cap = dir.join("bad-cap");
    assert_fails(&process(&["--video", s(&bad), "--out", s(&cap)]), &cap, "reading the video");
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(unix)]
fn script(dir: &Path, name: &str, body: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(name);
    std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).expect("script");
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    p
}

#[test]
#[cfg(unix)]
fn bad_input_is_a_clear_error_that_leaves_no_capture() {
    let dir = scratch("bad");
    let cap = dir.join("cap");
    let photos = dir.join("photos");
    std::fs::create_dir_all(&photos).expect("photos");
    assert_fails(&process(&["--images", s(&photos), "--out", s(&cap)]), &cap, "is empty");
    std::fs::write(photos.join("notes.txt"), b"x").expect("write");
    assert_fails(&process(&["--images", s(&photos), "--out", s(&cap)]), &cap, "no PNG or JPEG image (found notes.txt)");
    let png = |name: &str, w: u32, h: u32| {
        image::save_buffer(photos.join(name), &vec![90u8; (w * h * 3) as usize], w, h, image::ColorType::Rgb8)
            .expect("png");
    };
    png("a.png", 32, 24);
    assert_fails(&process(&["--images", s(&photos), "--out", s(&cap)]), &cap, "one image (a.png)");
    png("b.png", 24, 32);
    assert_fails(&process(&["--images", s(&photos), "--out", s(&cap)]), &cap, "b.png is 24×32 but a.png is 32×24");
    std::fs::remove_file(photos.join("b.png")).expect("rm");
    png("b.png", 32, 24);

    // Flags out of their bounds, refused before anything runs (no COLMAP is needed to see it).
    let refused = |extra: &[&str], needle: &str| {
        let mut args = vec!["--images", s(&photos), "--out", s(&cap)];
        args.extend_from_slice(extra);
        assert_fails(&process(&args), &cap, needle);
    };
    refused(&["--camera-model", "PINHOLEX"], "\"PINHOLEX\" is not a COLMAP camera model");
    refused(&["--camera-model", "OPENCV_FISHEYE"], "OPENCV_FISHEYE: the loader cannot undistort it");
    refused(&["--downscale", "1"], "--downscale 1: a factor from 2 to 64");
    refused(&["--timeout", "0"], "--timeout 0: seconds");
    let video = dir.join("v.mp4");
    std::fs::write(&video, b"x").expect("write");
    assert_fails(&process(&["--video", s(&video), "--frames", "1", "--out", s(&cap)]), &cap, "--frames 1: from 2 to");
    // No COLMAP: one line saying how to install it.
    let missing = dir.join("no-such-colmap");
    let o = process(&["--images", s(&photos), "--out", s(&cap), "--colmap", s(&missing)]);
    assert_fails(&o, &cap, "COLMAP is not installed");
    // A COLMAP that crashes: the signal, the stage and the log, kept beside --out.
    let crash = script(&dir, "crash", "echo 'Processed file [1/2]'; kill -SEGV $$");
    let o = process(&["--images", s(&photos), "--out", s(&cap), "--colmap", s(&crash)]);
    let last = assert_fails(&o, &cap, "COLMAP features crashed (signal 11)");
    assert!(last.contains("cap.colmap.log"), "{last}");
    assert!(std::fs::read_to_string(dir.join("cap.colmap.log")).expect("log").contains("Processed file [1/2]"));
    // One that hangs: stopped by --timeout.
    let hang = script(&dir, "hang", "exec sleep 30");
    let t = std::time::Instant::now();
    let o = process(&["--images", s(&photos), "--out", s(&cap), "--colmap", s(&hang), "--timeout", "1"]);
    assert_fails(&o, &cap, "ran past --timeout");
    assert!(t.elapsed().as_secs() < 15, "the timeout did not stop it: {:?}", t.elapsed());
    // An existing --out is never written into.
    std::fs::create_dir_all(&cap).expect("mkdir");
    let o = process(&["--images", s(&photos), "--out", s(&cap)]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists: choose a new folder"));
    assert_eq!(std::fs::read_dir(&cap).expect("ls").count(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}
