//! Typed errors of the models crate.

use std::fmt;
use std::path::PathBuf;

/// One variable whose shape in a checkpoint differs from the configuration's.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct ShapeMismatch {
    pub name: String,
    pub expected: Vec<i64>,
    pub found: Vec<i64>,
}

/// What a checkpoint holds that the configured network does not (and the reverse).
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct CheckpointMismatch {
    /// Variables the configured network has that the file lacks.
    pub missing: Vec<String>,
    /// Variables in the file that the configured network does not have.
    pub unexpected: Vec<String>,
    /// Variables present in both with different shapes.
    pub mis_shaped: Vec<ShapeMismatch>,
}

impl CheckpointMismatch {
    pub fn is_empty(&self) -> bool {
        self.missing.is_empty() && self.unexpected.is_empty() && self.mis_shaped.is_empty()
    }
}

impl fmt::Display for CheckpointMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Long lists are cut: the counts say how big the problem is, a few names say where.
        const SHOW: usize = 12;
        fn list(f: &mut fmt::Formatter<'_>, what: &str, names: &[String]) -> fmt::Result {
            if names.is_empty() {
                return Ok(());
            }
            write!(f, "{} {what}: ", names.len())?;
            for (i, n) in names.iter().take(SHOW).enumerate() {
                if i > 0 {
                    write!(f, ", ")?;
                }
                write!(f, "{n}")?;
            }
            if names.len() > SHOW {
                write!(f, ", ... ({} more)", names.len() - SHOW)?;
            }
            write!(f, "; ")
        }
        list(f, "missing", &self.missing)?;
        list(f, "unexpected", &self.unexpected)?;
        if !self.mis_shaped.is_empty() {
            write!(f, "{} mis-shaped: ", self.mis_shaped.len())?;
            for (i, m) in self.mis_shaped.iter().take(SHOW).enumerate() {
                if i > 0 {
                    write!(f, ", ")?;
                }
                write!(f, "{} (expected {:?}, found {:?})", m.name, m.expected, m.found)?;
            }
            if self.mis_shaped.len() > SHOW {
                write!(f, ", ... ({} more)", self.mis_shaped.len() - SHOW)?;
            }
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("invalid model configuration: {0}")]
    InvalidConfig(String),

    #[error("invalid input {what}: expected {expected}, got {got}")]
    InvalidInput { what: &'static str, expected: String, got: String },

    #[error("unknown device {0:?}: expected \"cpu\", \"cuda\" or \"cuda:N\"")]
    UnknownDevice(String),

    #[error("device {0:?} requested but CUDA is not available in this libtorch build")]
    CudaUnavailable(String),

    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },

    #[error("{path}: invalid model configuration JSON: {source}")]
    ConfigJson { path: PathBuf, source: serde_json::Error },

    #[error("{path}: libtorch: {source}")]
    Torch { path: PathBuf, source: tch::TchError },

    #[error("{path}: checkpoint does not match the configured network ({variant}): {mismatch}")]
    CheckpointMismatch { path: PathBuf, variant: String, mismatch: CheckpointMismatch },

    #[error("{path}: {name}: {problem}")]
    BadWeights { path: PathBuf, name: String, problem: String },

    #[error("{path}: checkpoint weights must be a `.safetensors` file")]
    NotSafetensors { path: PathBuf },

    #[error("libtorch: {0}")]
    Tch(#[from] tch::TchError),
}
