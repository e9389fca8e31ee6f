//! Decides which environment-dependent tests this machine skips (see `skips.rs`).

include!("skips.rs");

fn main() {
    println!("cargo::rerun-if-changed=skips.rs");
    detect_skips(&Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
}
