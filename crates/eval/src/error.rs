//! Typed errors of evaluation; file errors name the file.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("invalid evaluation configuration: {0}")]
    Config(String),

    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },

    #[error("{path}: {message}")]
    Data { path: PathBuf, message: String },

    #[error(transparent)]
    Features(#[from] structmdc_features::FeaturesError),

    #[error(transparent)]
    Mesh(#[from] structmdc_mesh::MeshError),

    // Boxed: the model and training errors are large, and every `Result` here would carry them.
    #[error("{path}: {source}")]
    Model { path: PathBuf, source: Box<structmdc_models::ModelError> },

    #[error(transparent)]
    Train(Box<structmdc_train::TrainError>),

    #[error(transparent)]
    Infer(Box<structmdc_infer::InferError>),

    #[error("{path}: metrics: {source}")]
    Metrics { path: PathBuf, source: structmdc_metrics::MetricsError },

    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),

    #[error("{path}: JSON: {source}")]
    Json { path: PathBuf, source: serde_json::Error },
}

impl EvalError {
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        EvalError::Io { path: path.as_ref().to_path_buf(), source }
    }
    pub fn data(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        EvalError::Data { path: path.as_ref().to_path_buf(), message: message.into() }
    }
    pub fn model(path: impl AsRef<Path>, source: structmdc_models::ModelError) -> Self {
        EvalError::Model { path: path.as_ref().to_path_buf(), source: Box::new(source) }
    }
}

impl From<structmdc_train::TrainError> for EvalError {
    fn from(e: structmdc_train::TrainError) -> Self {
        EvalError::Train(Box::new(e))
    }
}

impl From<structmdc_infer::InferError> for EvalError {
    fn from(e: structmdc_infer::InferError) -> Self {
        EvalError::Infer(Box::new(e))
    }
}

pub type Result<T, E = EvalError> = std::result::Result<T, E>;
