use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use structmdc_features::FeaturesError;

/// Errors that stop a whole preparation run (the dataset cannot be enumerated, the output folder
/// cannot be written, the configuration is invalid). A bad *frame* is not an error of the run:
/// it is recorded as a [`FailedFrame`] and the run goes on.
#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    #[error(transparent)]
    Features(#[from] FeaturesError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("{root}: {message}")]
    Dataset { root: PathBuf, message: String },
    /// NYUv2 preparation was asked for in a build without the `hdf5` feature.
    #[error(
        "prepare_nyu needs HDF5 support, which this build lacks: install the system HDF5 library \
         (Debian/Ubuntu: `apt-get install libhdf5-dev pkg-config`) and rebuild with the `hdf5` \
         feature of structmdc-prepare (e.g. `cargo run --release -p xtask --features structmdc-prepare/hdf5 -- prepare-nyu ...`)"
    )]
    Hdf5Unavailable,
    #[error("{path}: {message}")]
    Hdf5 { path: PathBuf, message: String },
}

pub type Result<T, E = PrepareError> = std::result::Result<T, E>;

impl PrepareError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        PrepareError::Io { path: path.into(), source }
    }
}

/// A frame that could not be prepared: the file at fault and what is wrong with it. The frame's
/// outputs are not stamped, so a later run retries it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FailedFrame {
    pub sequence: String,
    pub timestamp: String,
    /// The input (or output) file the failure is about.
    pub file: PathBuf,
    /// The full error message (it names the file too).
    pub message: String,
}

/// A frame-level failure before it is tagged with its sequence and timestamp.
#[derive(Debug, Clone)]
pub(crate) struct FrameError {
    pub file: PathBuf,
    pub message: String,
}

impl FrameError {
    #[cfg_attr(not(feature = "hdf5"), allow(dead_code))]
    pub fn new(file: impl AsRef<Path>, message: impl std::fmt::Display) -> Self {
        Self { file: file.as_ref().to_path_buf(), message: message.to_string() }
    }

    /// A features-crate error: every variant names its file, which becomes `file`.
    pub fn features(e: FeaturesError) -> Self {
        let file = match &e {
            FeaturesError::Io { path, .. }
            | FeaturesError::Decode { path, .. }
            | FeaturesError::WrongFormat { path, .. }
            | FeaturesError::WrongSize { path, .. }
            | FeaturesError::Invalid { path, .. }
            | FeaturesError::Parse { path, .. }
            | FeaturesError::NonFinite { path, .. }
            | FeaturesError::TooLarge { path, .. }
            | FeaturesError::Json { path, .. } => path.clone(),
            FeaturesError::MissingListEntry { entry, .. } => entry.clone(),
            FeaturesError::ListLengthMismatch { list, .. } => list.clone(),
            FeaturesError::OutputOverInput(g) => g.path().to_path_buf(),
        };
        Self { file, message: e.to_string() }
    }

    /// An error without a path of its own (detection, meshing), attributed to `file`.
    pub fn about(file: impl AsRef<Path>, e: impl std::fmt::Display) -> Self {
        let file = file.as_ref();
        Self { file: file.to_path_buf(), message: format!("{}: {e}", file.display()) }
    }
}

impl From<FeaturesError> for FrameError {
    fn from(e: FeaturesError) -> Self {
        FrameError::features(e)
    }
}
