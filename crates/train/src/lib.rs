//! # structmdc-train
//!
//! Unsupervised training of the Struct-MDC depth-completion networks (paper Sec. IV-A,
//! docs/method.md §4-5): the depth network of one ablation variant and the pose network are trained
//! together on triplets `(t-k, t, t+k)` of the prepared layout with the photometric, sparse and
//! smoothness losses of `structmdc-losses`; no ground truth is used except for validation.
//!
//! Entry point: [`run_training`]`(&TrainConfig, &TrainOverrides) -> Result<TrainReport>`.
//! A run writes into `OUT`:
//! - `checkpoints/step-<N>/` (depth network `model.safetensors` + `config.json` loadable by the
//!   models crate, `pose_net.safetensors`, `adam.safetensors`, `state.json`) written atomically,
//!   and `checkpoints/latest` naming the newest ([`checkpoint`]);
//! - `train_log.jsonl` (one [`TrainRecord`] a step: lr, every loss term, time split into loading,
//!   forward and backward), `val_log.jsonl` ([`ValRecord`]: MAE, RMSE, iMAE, iRMSE, deltas on the
//!   test list at full image size), `loss_curve.png` (drawn by `structmdc-viz`), `train_config.json`
//!   (the configuration the weights were trained with), `resumes.jsonl` ([`ResumeRecord`]: every
//!   `--resume`, with the fields it changed).
//!
//! A resume under a configuration that shapes training otherwise than the checkpoint's is refused
//! (`TrainError::ResumeConfigChanged`); what may change is decided field by field in [`resume`].
//!
//! Data ([`data`], [`loader`]): random crops shared by the three frames (K's principal point
//! shifted), feature-removal augmentation (half of the samples lose 30-60% of their features),
//! and the network input recomputed from the remaining features by `structmdc-infer`'s
//! `frame_inputs` (sparse depth of points for P, points and line pixels for P+L, the structural
//! sketch's mesh depth and mask for P+L+M and P+L+M+R), the one path validation, evaluation and
//! `structmdc complete` use too. The sparse-loss target is the sparse depth of the remaining points and line pixels.
//! Batches are built on worker threads, deterministically from `(seed, batch index)`, so a
//! resumed run sees exactly the batches an uninterrupted one would.
//!
//! On a GPU ([`TrainConfig::device`]) the loop keeps the device busy: a step reads back to the
//! host once (its record's values, together), batches are copied from page-locked memory without
//! blocking, and the starting weights are drawn on the CPU and moved ([`init_networks`]), so a GPU
//! run starts from a CPU run's weights; docs/gpu.md.
//!
//! Written by hand: Adam ([`adam`]; tch's optimiser state cannot be saved, and a resume must
//! keep the moments), the loader (a bounded job channel and reordering is all it takes; no crate
//! gives determinism independent of the number of workers) and the checkpoint layout.

pub mod adam;
pub mod average;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod device;
pub mod diagnostics;
pub mod error;
pub mod loader;
pub mod resume;
mod train;

pub use adam::Adam;
pub use checkpoint::{latest_checkpoint, list_checkpoints, read_state, verify_checkpoint, TrainState};
pub use config::{
    AdamConfig, AugmentConfig, CropType, ModelSize, PoseInput, PosePairs, PoseSource, Precision, ScheduleUnit, Supervision, TrainConfig,
    TrainOverrides,
};
pub use device::{is_auto, resolve_device_name, AutoDevice, AUTO_DEVICE};
pub use diagnostics::{run_diagnostics, DiagnoseConfig, DiagnosticsRecord, DiagnosticsReport, PoseBatchNorm};
pub use error::{Result, TrainError};
pub use resume::{check_resume, ConfigChange, ResumeCheck, ResumeRecord, RESUME_LOG};
pub use train::{
    best_mae_rmse, best_mae_rmse_checkpoint, best_validation_checkpoint, init_networks, read_log, redraw_loss_curve, run_training,
    validate, validation_subset, Networks, StepTimes, TrainRecord, TrainReport, Trainer, ValRecord, CONFIG_COPY, LOSS_CURVE, TRAIN_LOG,
    VAL_LOG,
};
