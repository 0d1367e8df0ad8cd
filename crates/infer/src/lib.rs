//! # structmdc-infer
//!
//! The one path from a frame to a network's prediction: a frame's image, its point and line
//! features (or precomputed mesh or sparse depth, as the authors' processed data holds them) and K
//! become the arrays a depth network takes ([`InferenceInput`]), made as the checkpoint's training
//! made them ([`InputSpec::for_checkpoint`]); [`InferenceInput::predict`] runs the network.
//! Training's validation, `structmdc eval` and `structmdc complete` all go through here, so a
//! network sees the same input wherever it runs. Training's own sample loading (crops,
//! augmentation) builds on [`frame_inputs`] and the array helpers in [`frame`].

pub mod error;
pub mod frame;
pub mod input;
pub mod spec;

pub use error::{InferError, Result};
pub use frame::{crop_map, frame_inputs, image_chw, k_row_major, network_validity, Crop, FrameInputs};
pub use input::{centre_ground_truth, inference_input, inference_input_from_maps, InferenceInput, PrecomputedDepth};
pub use spec::{InputSpec, TRAINING_STATE_FILE};
