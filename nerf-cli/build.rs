//! Decides which environment-dependent tests this machine skips (see `tests/skips.rs`).

include!("../tests/skips.rs");

fn main() {
    println!("cargo::rerun-if-changed=../tests/skips.rs");
    detect_skips(&Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
}
