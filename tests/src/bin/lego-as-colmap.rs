//! Writes a NeRF-synthetic (Blender) scene as a COLMAP capture from its known poses, for the
//! COLMAP bench suite (`configs/bench/colmap_lego.toml`), since no COLMAP capture is shipped:
//! `OUT/sparse/0` in COLMAP's binary format (one camera, every train and val frame, no sparse
//! points) and the photos copied to `OUT/images/{train,val}/`. The tests write the same
//! models (`tests/tests/colmap.rs`) and check them against the Blender loader.
//!
//!   cargo run --release -p nerf-tests --bin lego-as-colmap -- ../shared/data/nerf_synthetic/lego_100 runs/lego-colmap

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use nerf_data::formats::colmap::write_model;
use nerf_tests::colmap_writer::{blender_frames, colmap_model};

fn main() -> Result<()> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [scene, out] = args.as_slice() else {
        bail!("usage: lego-as-colmap SCENE_DIR OUT_DIR (a NeRF-synthetic folder with transforms_train.json)");
    };
    if out.exists() {
        bail!("{} exists: choose a new folder (nothing was written)", out.display());
    }
    let frames = blender_frames(scene).with_context(|| format!("reading {}", scene.display()))?;
    write_model(&colmap_model(&frames, &[]), &out.join("sparse/0"), true)
        .with_context(|| format!("writing {}", out.join("sparse/0").display()))?;
    for (name, _) in &frames {
        let (from, to) = (scene.join(name), out.join("images").join(name));
        if let Some(dir) = to.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        std::fs::copy(&from, &to).with_context(|| format!("copying {}", from.display()))?;
    }
    println!("{}: {} images, one camera, sparse/0 in COLMAP's binary format", out.display(), frames.len());
    Ok(())
}
