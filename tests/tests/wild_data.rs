//! The wild-data transform (`[data.wild]`, `nerf-cli wild`): seeded, training images only, and
//! the written copy equal to the in-memory transform.

use nerf_data::{Split, WildOptions, load_split, write_wild_blender};
use nerf_tests::shared_data;

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn the_wild_lego_changes_only_training_images_and_the_written_copy_matches() {
    let source = shared_data(
        "the_wild_lego_changes_only_training_images_and_the_written_copy_matches",
        "nerf_synthetic/lego_100",
    );
    // lego_100 with a test split too (its val frames listed again), so that both held-out
    // splits are checked: the images are links to the shared folder's, the JSONs copies.
    let lego = std::env::temp_dir().join(format!("nerf-wild-src-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&lego);
    std::fs::create_dir_all(&lego).expect("scratch");
    for dir in ["train", "val"] {
        std::os::unix::fs::symlink(source.join(dir), lego.join(dir)).expect("link");
    }
    for name in ["transforms_train.json", "transforms_val.json"] {
        std::fs::copy(source.join(name), lego.join(name)).expect("copy");
    }
    std::fs::copy(source.join("transforms_val.json"), lego.join("transforms_test.json")).expect("copy");
    let sets = [
        format!("data.path={:?}", lego.display().to_string()),
        "data.kind=\"blender\"".into(),
        "model.kind=\"nerf\"".into(),
        "train.batch_size=64".into(),
        "data.wild.enabled=true".into(),
    ];
    let config = nerf_core::config::load_config_str("", "(test)", &sets).expect("config").config;
    let mut clean = config.data.clone();
    clean.wild.enabled = false;
    let wild = load_split(&config.data, Split::Train).expect("wild train");
    let plain = load_split(&clean, Split::Train).expect("clean train");
    assert_eq!(wild, load_split(&config.data, Split::Train).expect("again"), "seeded: the same every time");
    assert!(wild.frames.iter().zip(&plain.frames).all(|(w, p)| w.image != p.image && w.camera == p.camera));
    for split in [Split::Val, Split::Test] {
        assert_eq!(
            load_split(&config.data, split).expect("wild val"),
            load_split(&clean, split).expect("val"),
            "{split:?} untouched"
        );
    }
    // The written copy: val/test files byte for byte, training images the in-memory transform.
    let out = std::env::temp_dir().join(format!("nerf-wild-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let manifest = write_wild_blender(&lego, &out, &WildOptions::default()).expect("write");
    assert_eq!(manifest.frames.len(), plain.frames.len());
    let occluded = manifest.frames.iter().filter(|f| !f.occluders.is_empty()).count();
    assert!(occluded > plain.frames.len() / 4 && occluded < plain.frames.len() * 3 / 4, "{occluded} occluded");
    for name in ["transforms_val.json", "transforms_test.json", "val/r_0.png", "val/r_99.png", "transforms_train.json"]
    {
        assert_eq!(
            std::fs::read(lego.join(name)).expect("source"),
            std::fs::read(out.join(name)).expect("copy"),
            "{name}"
        );
    }
    let mut copy = clean.clone();
    copy.path = out.display().to_string();
    let written = load_split(&copy, Split::Train).expect("written train");
    assert!(
        written.frames.iter().zip(&wild.frames).all(|(a, b)| a.image == b.image),
        "the copy is the in-memory transform"
    );
    assert!(write_wild_blender(&lego, &out, &WildOptions::default()).is_err(), "a non-empty output folder is refused");
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&lego);
}
