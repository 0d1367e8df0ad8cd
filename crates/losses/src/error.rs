//! Typed errors: every check names the argument and what was wrong with it, so a caller sees
//! "target_depth: expected \[B,1,H,W\], got \[2,3,48,64\]" instead of a libtorch panic.

use thiserror::Error;

/// What can go wrong when computing a loss.
#[derive(Debug, Error)]
pub enum LossError {
    /// A tensor does not have the shape the loss needs.
    #[error("{name}: expected shape {expected}, got {got:?}")]
    Shape {
        /// Argument name, e.g. `"target_depth"`.
        name: &'static str,
        /// The expected layout, e.g. `"[B,1,H,W]"` or `"[2,1,48,64]"`.
        expected: String,
        /// The shape that was passed.
        got: Vec<i64>,
    },
    /// A tensor is not floating point, or its kind differs from the others.
    #[error("{name}: expected floating-point kind {expected:?}, got {got:?}")]
    Kind {
        /// Argument name.
        name: &'static str,
        /// The kind of the reference tensor (the predicted depth).
        expected: tch::Kind,
        /// The kind that was passed.
        got: tch::Kind,
    },
    /// A tensor lives on another device than the others.
    #[error("{name}: expected device {expected:?}, got {got:?}")]
    Device {
        /// Argument name.
        name: &'static str,
        /// The device of the reference tensor.
        expected: tch::Device,
        /// The device of the offending tensor.
        got: tch::Device,
    },
    /// The image is too small for the operation (bilinear sampling, reflection padding and
    /// finite differences all need at least 2 x 2 pixels).
    #[error("{name}: image of {height}x{width} pixels is too small (need at least 2x2)")]
    TooSmall {
        /// Argument name.
        name: &'static str,
        /// Rows.
        height: i64,
        /// Columns.
        width: i64,
    },
    /// A configuration value is out of range.
    #[error("invalid loss configuration: {0}")]
    Config(String),
    /// libtorch reported an error.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

/// Result alias for this crate.
pub type Result<T> = std::result::Result<T, LossError>;

/// Checks that `t` is `[B, C, H, W]` with the given `channels`, returning `(B, H, W)`.
pub(crate) fn check_bchw(t: &tch::Tensor, name: &'static str, channels: i64) -> Result<(i64, i64, i64)> {
    let size = t.size();
    match size.as_slice() {
        &[b, c, h, w] if c == channels => {
            if h < 2 || w < 2 {
                return Err(LossError::TooSmall { name, height: h, width: w });
            }
            Ok((b, h, w))
        }
        _ => Err(LossError::Shape { name, expected: format!("[B,{channels},H,W]"), got: size }),
    }
}

/// Checks that `t` has exactly the shape `want`.
pub(crate) fn check_shape(t: &tch::Tensor, name: &'static str, want: &[i64]) -> Result<()> {
    let size = t.size();
    if size.as_slice() != want {
        return Err(LossError::Shape { name, expected: format!("{want:?}"), got: size });
    }
    Ok(())
}

/// Checks that `t` has the same floating-point kind and device as the reference tensor.
pub(crate) fn check_like(t: &tch::Tensor, name: &'static str, reference: &tch::Tensor) -> Result<()> {
    let (kind, want_kind) = (t.kind(), reference.kind());
    if kind != want_kind || !t.is_floating_point() {
        return Err(LossError::Kind { name, expected: want_kind, got: kind });
    }
    let (device, want_device) = (t.device(), reference.device());
    if device != want_device {
        return Err(LossError::Device { name, expected: want_device, got: device });
    }
    Ok(())
}
