use std::path::PathBuf;

/// Where a config value came from: a file and line, or a `--set` argument.
pub type Origin = String;

/// Config errors. Each message names the file (or `--set` argument), the line where known,
/// and the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax error (toml's message carries line, column and the offending text).
    #[error("{origin}: invalid TOML: {message}")]
    Syntax { origin: Origin, message: String },
    #[error("{origin}: unknown key `{key}`{}", suggestion_text(.suggestion))]
    UnknownKey { origin: Origin, key: String, suggestion: Option<String> },
    #[error("{origin}: wrong type for `{key}`: {message}")]
    WrongType { origin: Origin, key: String, message: String },
    #[error("{origin}: invalid value for `{key}`: {message}")]
    Invalid { origin: Origin, key: String, message: String },
    #[error("{origin}: `extends` chain loops back to {path}")]
    ExtendsCycle { origin: Origin, path: PathBuf },
    #[error("--set `{arg}`: {message}")]
    BadSet { arg: String, message: String },
}

fn suggestion_text(s: &Option<String>) -> String {
    match s {
        Some(s) => format!("; did you mean `{s}`?"),
        None => String::new(),
    }
}

impl ConfigError {
    /// The dotted key at fault, where the error has one.
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::UnknownKey { key, .. } | Self::WrongType { key, .. } | Self::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }
}
