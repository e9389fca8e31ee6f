//! One module per subcommand.

pub mod eval;
pub mod fit;
pub mod inspect;
pub mod render;
