use std::path::PathBuf;

/// Errors of the data loaders. Every variant names the file (and, for scenes, the frame or key).
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file does not exist.
    #[error("image file not found: {path}")]
    NotFound { path: PathBuf },
    /// The file exists but could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is empty (0 bytes).
    #[error("image file is empty (0 bytes): {path}")]
    Empty { path: PathBuf },
    /// The bytes are not a decodable PNG/JPEG (truncated, wrong format, ...).
    #[error("cannot decode image {path}: {message}")]
    Decode { path: PathBuf, message: String },
    /// The image decoded to zero width or height.
    #[error("image has no pixels ({width}x{height}): {path}")]
    NoPixels { path: PathBuf, width: u32, height: u32 },
    /// Writing an output file failed; the previous file, if any, is untouched.
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Encoding an image for writing failed.
    #[error("cannot encode image {path}: {message}")]
    Encode { path: PathBuf, message: String },
}
