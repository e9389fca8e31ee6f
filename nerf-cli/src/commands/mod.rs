//! One module per subcommand.

pub mod bench;
pub mod eval;
pub mod export;
pub mod fit;
pub mod inspect;
pub mod process;
pub mod render;
pub mod stereo;
pub mod sweep;
pub mod view;
pub mod wild;
