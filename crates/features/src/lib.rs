//! # structmdc-features
//!
//! The vocabulary every other structmdc crate speaks: point features `(x, y, z)`, line features
//! `(x_s, y_s, z_s, x_e, y_e, z_e)` (pixels and metres, as in the paper's Eq. 1), a frame's features
//! with its image size and intrinsics `K`, camera poses, dense depth maps, and the readers and
//! writers for the VOID on-disk layout and for the per-frame features JSON.
//!
//! This crate has no libtorch dependency and sits at the bottom of the data flow
//! (features -> mesh -> raster -> model -> losses/metrics).
//!
//! ## I/O
//! - depth PNG (16-bit, metres x 256, 0 = invalid), validity maps (16-bit 0 / 256), 8-bit masks,
//!   RGB images: [`read_depth_png`], [`write_depth_png`], [`read_validity_png`],
//!   [`write_validity_png`], [`write_mask_png8`], [`read_rgb`], [`write_rgb`];
//! - depth EXR (one f32 channel `Z`, lossless): [`read_depth_exr`], [`write_depth_exr`];
//! - `K.txt` and `absolute_pose` text matrices: [`read_intrinsics`], [`read_pose`] and writers;
//! - VOID list files and the whole layout: [`read_list`], [`VoidDataset`], [`VoidWriter`];
//! - the features file users write from their SLAM: [`read_features_json`],
//!   [`read_features_csv`] (format in `docs/features-format.md`).
//!
//! ## Shared helpers
//! - [`geometry`]: the image rectangle convention (pixel centres at integers) and the one segment
//!   clipper, [`clip_segment`];
//! - [`layout`]: the prepared layout's paths, [`PreparedFrame`] and [`FileKind`];
//! - [`stats::median`] and the seeded generator [`rng_for`].
//!
//! Jobs call [`refuse_output_over_inputs`] before writing, so an output never overwrites an input.
//!
//! Every writer is atomic ([`atomic_write`]: temp file in the same folder, then rename), so an
//! interrupted run never leaves a truncated output behind.
//!
//! Written by hand: the text formats (a few lines each; a CSV or matrix crate would add
//! dependencies without removing checks we need anyway) and the VOID layout logic. PNG and EXR
//! coding use the `image` and `exr` crates.

mod atomic;
mod budget;
pub mod distortion;
mod error;
mod exr_io;
mod features_io;
pub mod geometry;
mod guard;
pub mod layout;
mod list;
mod mask;
mod png_io;
pub mod rng;
pub mod stats;
mod text_io;
mod types;
mod void;

pub use atomic::{atomic_write, atomic_write_bytes};
pub use budget::{apply_budget, distance_to_segment, select_features, BudgetSelection, FeatureBudget};
pub use distortion::{sample_rgb_bilinear, Distortion, DistortionError, UndistortMap};
pub use error::{FeaturesError, Result};
pub use exr_io::{read_depth_exr, write_depth_exr, DEPTH_EXR_CHANNEL};
pub use features_io::{
    features_to_json_string, parse_features_csv, parse_features_json, read_features_csv, read_features_json, validate_frame,
    write_features_csv, write_features_json, FEATURES_JSON_VERSION,
};
pub use geometry::{clip_segment, ClippedSegment, Rect};
pub use guard::{refuse_output_over_inputs, same_file, GuardError};
pub use layout::{FileKind, PreparedFrame};
pub use list::{check_equal_lengths, check_list_entries_exist, read_list, read_list_in, read_list_raw, resolve_list_entry, write_list};
pub use mask::Mask;
pub use png_io::{
    depth_to_png_value, max_image_pixels, png_value_to_depth, read_depth_png, read_depth_png_sized, read_rgb, read_rgb_sized,
    read_validity_png, read_validity_png_sized, set_max_image_pixels, write_depth_png, write_mask_png8, write_rgb, write_validity_png,
    DEFAULT_MAX_IMAGE_PIXELS, DEPTH_PNG_MAX_M, DEPTH_PNG_SCALE, VALIDITY_PNG_VALID,
};
pub use rng::rng_for;
pub use stats::{median, peak_rss_mib, reset_peak_rss};
pub use text_io::{read_intrinsics, read_pose, validate_pose, write_intrinsics, write_pose, write_pose_3x4, POSE_ORTHONORMAL_TOLERANCE};
pub use types::*;
pub use void::{
    density_dir_name, lexical_abs, list_file_name, BadVoidEntry, Split, VoidDataset, VoidSample, VoidSampleData, VoidSequence, VoidWriter,
    VoidWriterReport, VOID_LIST_KINDS,
};
// Re-exported so callers need no direct `image` dependency for the RGB type.
pub use image::RgbImage;
