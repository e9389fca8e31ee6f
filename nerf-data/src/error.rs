use std::path::PathBuf;

/// Errors of the data loaders. Every variant names the file (and, for scenes, the frame or key).
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file does not exist.
    #[error("file not found: {path}")]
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
    /// A scene's JSON could not be parsed (serde_json's message names line and column).
    #[error("malformed JSON in {path}: {message}")]
    Json { path: PathBuf, message: String },
    /// A required key is absent or unusable.
    #[error("{path}: {message}")]
    BadKey { path: PathBuf, message: String },
    /// A frame's transform is not a finite 4×4 matrix.
    #[error("{path}: frame `{frame}`: transform_matrix {reason}")]
    BadTransform { path: PathBuf, frame: String, reason: String },
    /// Images listed by a scene are missing (all of them are named).
    #[error(
        "{path}: {count} of {total} frames have no image file: {list}{hint}",
        count = missing.len(),
        list = missing.join(", ")
    )]
    MissingImages { path: PathBuf, total: usize, missing: Vec<String>, hint: String },
    /// A frame's image size differs from the first frame's.
    #[error("{path}: frame `{frame}` is {got_w}x{got_h} but the first frame is {want_w}x{want_h}")]
    MixedSizes { path: PathBuf, frame: String, want_w: usize, want_h: usize, got_w: usize, got_h: usize },
    /// A frame's camera cannot make rays (see `Camera::problem`).
    #[error("{path}: frame `{frame}`: the camera {reason}")]
    BadCamera { path: PathBuf, frame: String, reason: String },
    /// `data.downscale` leaves an image with no pixels.
    #[error("{path}: data.downscale = {factor} leaves no pixels of this {width}x{height} image")]
    DownscaleTooLarge { path: PathBuf, factor: usize, width: usize, height: usize },
    /// A split holds no frames.
    #[error("{path}: the {split} split has no frames")]
    EmptySplit { path: PathBuf, split: String },
    /// A `.npy` file has the wrong magic, header, dtype or shape.
    #[error("{path}: {message}")]
    Npy { path: PathBuf, message: String },
    /// A COLMAP model file is malformed: `at` is the line of a text file or the byte offset in
    /// a binary one.
    #[error("{path}: {at}: {message}")]
    Colmap { path: PathBuf, at: String, message: String },
    /// No known scene layout was found in a folder.
    #[error(
        "{path}: not a scene folder (expected transforms_train.json, transforms.json, poses_bounds.npy or a COLMAP \
         model: sparse/0/cameras.bin or cameras.txt)"
    )]
    UnknownLayout { path: PathBuf },
    /// Encoding an image for writing failed.
    #[error("cannot encode image {path}: {message}")]
    Encode { path: PathBuf, message: String },
}
