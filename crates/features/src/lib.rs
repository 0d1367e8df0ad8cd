//! # structmdc-features
//!
//! The vocabulary every other structmdc crate speaks: point features `(x, y, z)`, line features
//! `(x_s, y_s, z_s, x_e, y_e, z_e)` (pixels and metres, as in the paper's Eq. 1), a frame's features
//! with its image size and intrinsics `K`, camera poses, dense depth maps, and the readers and
//! writers for the VOID on-disk layout and for the per-frame features JSON.
//!
//! This crate has no libtorch dependency and sits at the bottom of the data flow
//! (features -> mesh -> raster -> model -> losses/metrics).

mod error;
mod types;

pub use error::{FeaturesError, Result};
pub use types::*;
