//! The Struct-MDC networks on libtorch (tch): KBNet's sparse-to-dense pool, calibrated back-projection
//! encoder and decoder, the mesh depth refinement (MDR) module, the pose network, and the four
//! ablation variants P, P+L, P+L+M, P+L+M+R as one [`DepthCompletionModel`] configured by
//! [`ModelConfig`].
//!
//! Layers follow docs/method.md §4 and, where it is silent, the public KBNet and Struct-MDC code;
//! each such choice is documented where it is made. All convolutions of the depth network are
//! bias-free with Xavier-normal weights, LeakyReLU 0.2, no batch norm. The pose network is a separate
//! struct ([`PoseNet`]), used only in training.
//!
//! Written by hand on tch rather than taken from a crate: no Rust crate implements these networks,
//! and tch's `nn` gives the convolutions, pooling and variable store they need. Checkpoints are
//! safetensors via `VarStore`, plus `config.json`, with a strict name/shape check on load.

mod checkpoint;
mod config;
mod decoder;
mod encoder;
mod error;
mod front_end;
pub mod host;
mod import;
mod layers;
pub mod macs;
mod mdr;
mod model;
mod pose;
mod report;
mod seed;

pub use checkpoint::{
    compare_with_var_store, load_checkpoint, load_checkpoint_with_config, load_var_store_checked, read_checkpoint_config, save_checkpoint,
    save_var_store, weights_path, CheckpointFiles, CONFIG_FILE,
};
pub use config::{device_name, parse_device, IntrinsicsScaling, ModelConfig, OutputHead, PoseNetConfig, Variant};
pub use decoder::{Decoder, DecoderBlock};
pub use encoder::{
    camera_coordinates, downsampled, encoder_channels, pinhole_inverse, scale_intrinsics, BlockOutput, CalibratedBackprojection,
    EncoderOutput, KbnetEncoder,
};
pub use error::{CheckpointMismatch, ModelError, ShapeMismatch};
pub use front_end::SparseToDensePool;
pub use import::{
    authors_parameter_count, authors_pose_parameter_count, import_depth, import_pose, save_import, AuthorsModel, ImportError,
    ImportOptions, ImportReport, ImportedDepth, ImportedPose, PoseImportReport, Skipped, IMPORT_REPORT_FILE, POSE_NET_CONFIG_FILE,
    POSE_NET_FILE,
};
pub use mdr::MeshDepthRefinement;
pub use model::{
    check_inputs, check_inputs_of_kind, fill_outward, DepthCompletionModel, FrontEnd, DECODER_PREFIX, ENCODER_PREFIX, MDR_PREFIX,
    MIN_INPUT_SIZE, POOL_PREFIX,
};
pub use pose::{pose_from_params, rotation_from_axis_angle, PoseNet};
pub use report::{
    bench_latency, bench_latency_with, measured_peak, parameter_counts, parameter_table, pose_net_parameters, run_bench, synthetic_inputs,
    BenchArgs, BenchReport, LatencyEntry, MeasuredPeak, ParameterReport,
};
pub use seed::{init_on_cpu, seed_generator, SeededGenerator};
