//! Typed errors of the training crate.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("invalid training configuration: {0}")]
    Config(String),

    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },

    #[error("{path}: {message}")]
    Data { path: PathBuf, message: String },

    #[error(transparent)]
    Features(#[from] structmdc_features::FeaturesError),

    #[error(transparent)]
    Mesh(#[from] structmdc_mesh::MeshError),

    #[error(transparent)]
    Model(#[from] structmdc_models::ModelError),

    #[error(transparent)]
    Loss(#[from] structmdc_losses::LossError),

    #[error(transparent)]
    Infer(#[from] structmdc_infer::InferError),

    #[error("{path}: checkpoint: {message}")]
    Checkpoint { path: PathBuf, message: String },

    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),

    #[error("data loader: {0}")]
    Loader(String),

    /// Network inputs that do not fit the network (variant, size).
    #[error("{0}")]
    Input(String),

    /// `--resume` of a run whose checkpoint was trained under a configuration that shapes
    /// training otherwise (see [`crate::resume`]); nothing in the run folder was changed.
    #[error(
        "cannot resume {}: its checkpoint was trained with another configuration: {} (pass --force to start afresh, or another --out)",
        .out.display(),
        crate::resume::describe(.changes)
    )]
    ResumeConfigChanged { out: PathBuf, checkpoint: PathBuf, changes: Vec<crate::resume::ConfigChange> },

    #[error("training diverged at step {step}: loss {loss}")]
    Diverged { step: u64, loss: f64 },
}

impl TrainError {
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        TrainError::Io { path: path.as_ref().to_path_buf(), source }
    }
    pub fn data(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        TrainError::Data { path: path.as_ref().to_path_buf(), message: message.into() }
    }
    pub fn checkpoint(path: impl AsRef<Path>, message: impl std::fmt::Display) -> Self {
        TrainError::Checkpoint { path: path.as_ref().to_path_buf(), message: message.to_string() }
    }
}

pub type Result<T, E = TrainError> = std::result::Result<T, E>;
