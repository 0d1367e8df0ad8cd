//! Typed errors of the inference crate.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum InferError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },

    #[error("{path}: checkpoint: {message}")]
    Checkpoint { path: PathBuf, message: String },

    #[error(transparent)]
    Mesh(#[from] structmdc_mesh::MeshError),

    #[error(transparent)]
    Model(#[from] structmdc_models::ModelError),

    /// Network inputs that do not fit the network (variant, size).
    #[error("{0}")]
    Input(String),
}

impl InferError {
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        InferError::Io { path: path.as_ref().to_path_buf(), source }
    }
    pub fn checkpoint(path: impl AsRef<Path>, message: impl std::fmt::Display) -> Self {
        InferError::Checkpoint { path: path.as_ref().to_path_buf(), message: message.to_string() }
    }
}

pub type Result<T, E = InferError> = std::result::Result<T, E>;
