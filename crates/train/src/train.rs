//! The training loop: [`run_training`].

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};
use structmdc_losses::{sparse_depth_loss, total_loss, LossInputs, Neighbour};
use structmdc_metrics::{evaluate_image, DepthErrors, MetricsAccumulator};
use structmdc_models::host::read_scalars;
use structmdc_models::{parse_device, DepthCompletionModel, PoseNet};
use tch::nn::VarStore;
use tch::Device;

use crate::adam::Adam;
use crate::average::WeightAverage;
use crate::checkpoint::{
    latest_checkpoint, list_checkpoints, load_training_checkpoint, read_state, recover_checkpoints, save_training_checkpoint, TrainState,
    CHECKPOINTS_DIR,
};
use crate::config::{PoseInput, PosePairs, PoseSource, Precision, Supervision, TrainConfig, TrainOverrides};
use crate::data::{load_val_frame, PreparedData};
use crate::error::{Result, TrainError};
use crate::loader::{Loader, LoaderSpec};
use crate::resume::{check_resume, ResumeRecord, RESUME_LOG};
use structmdc_features::layout::{FileKind, PreparedFrame, TRAIN_TRIPLETS_FILE};
use structmdc_infer::InputSpec;
use structmdc_viz::plot::{
    write_loss_curve, Series, PHOTOMETRIC_COLOR, SMOOTHNESS_COLOR, SPARSE_COLOR, TOTAL_COLOR, VAL_COLOR, VAL_RAW_COLOR,
};

pub const TRAIN_LOG: &str = "train_log.jsonl";
pub const VAL_LOG: &str = "val_log.jsonl";
pub const LOSS_CURVE: &str = "loss_curve.png";
pub const CONFIG_COPY: &str = "train_config.json";

/// Seconds spent per step, by stage. On CUDA the forward, backward and optimiser clocks are read
/// once the device has done the stage's work (`structmdc_models::host::synchronize`), not when
/// the host has queued it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StepTimes {
    /// Waiting for the loader plus building tensors on the training thread (on CUDA the batch's
    /// copy to the device runs on after it, inside `forward_s`).
    pub loading_s: f64,
    /// Depth network, pose network and loss.
    pub forward_s: f64,
    /// Backward pass.
    pub backward_s: f64,
    /// Adam's update (old logs without it read 0).
    #[serde(default)]
    pub optimizer_s: f64,
    /// A worker's time to build the batch (overlaps training when the loader keeps up).
    pub worker_build_s: f64,
}

impl StepTimes {
    /// The stages of a step on the training thread (what the worker time overlaps with).
    pub fn step_s(&self) -> f64 {
        self.loading_s + self.forward_s + self.backward_s + self.optimizer_s
    }

    /// "forward 61% backward 35% optimiser 2% loading 2%" of a mean step, with its length.
    pub fn breakdown(&self) -> String {
        let t = self.step_s().max(1e-12);
        format!(
            "{:.0} ms a step: forward {:.0}%, backward {:.0}%, optimiser {:.0}%, data loading {:.1}% (workers spend {:.0} ms a batch beside it)",
            t * 1e3,
            100.0 * self.forward_s / t,
            100.0 * self.backward_s / t,
            100.0 * self.optimizer_s / t,
            100.0 * self.loading_s / t,
            self.worker_build_s * 1e3
        )
    }
}

/// One line of `train_log.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainRecord {
    /// Steps done after this one (1 for the first step).
    pub step: u64,
    pub epoch: f64,
    pub lr: f64,
    pub loss: f64,
    pub photometric: f64,
    pub color: f64,
    pub structure: f64,
    pub sparse: f64,
    pub smoothness: f64,
    pub feature_pixels: i64,
    pub outliers_removed: i64,
    pub valid_fraction: f64,
    pub features_kept: usize,
    pub features_removed: usize,
    /// Ground-truth supervision's term: mean |depth - ground truth| (metres) over the pixels with
    /// ground truth, per image then over the batch (`None` in unsupervised runs and old logs; the
    /// unsupervised terms then read 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_truth_l1: Option<f64>,
    pub time: StepTimes,
}

/// One line of `val_log.jsonl`: the test-list metrics after `step` steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValRecord {
    pub step: u64,
    pub frames: usize,
    pub frames_without_valid_pixels: u64,
    pub metrics: Option<DepthErrors>,
    /// With a weight average ([`TrainConfig::weight_average_decay`]), `metrics` score the average
    /// (what the checkpoint's `model.safetensors` holds) and these the raw weights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub raw_metrics: Option<DepthErrors>,
    pub seconds: f64,
}

impl ValRecord {
    pub fn mae_mm(&self) -> Option<f64> {
        self.metrics.as_ref().map(|m| m.mae_mm)
    }
}

/// What a run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    pub out: PathBuf,
    pub variant: String,
    pub device: String,
    /// Step the run started from (0, or the resumed checkpoint's).
    pub start_step: u64,
    pub final_step: u64,
    pub total_steps: u64,
    pub triplets: usize,
    pub trainable_parameters: i64,
    /// The last checkpoint written (or loaded, if no step ran).
    pub final_checkpoint: Option<PathBuf>,
    /// The resume this run started with (`None`: a fresh run), as recorded in `resumes.jsonl`.
    #[serde(default)]
    pub resumed: Option<ResumeRecord>,
    /// Every validation of this run (the resumed part only).
    pub validations: Vec<ValRecord>,
    /// First and last training records of this run.
    pub first: Option<TrainRecord>,
    pub last: Option<TrainRecord>,
    pub steps_per_second: f64,
    /// Mean seconds per step over this run.
    pub mean_times: StepTimes,
    pub seconds: f64,
}

/// Keeps the lines of a JSON-lines log whose `step` is at most `max_step` (a resumed run rewrites
/// the steps after its checkpoint). Missing file: nothing to do.
fn truncate_log(path: &Path, max_step: u64) -> Result<()> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(TrainError::io(path, e)),
    };
    let mut kept = String::new();
    for line in text.lines() {
        let step = serde_json::from_str::<serde_json::Value>(line).ok().and_then(|v| v.get("step").and_then(|s| s.as_u64()));
        // A half-written last line of a killed run has no parsable step: dropped.
        if matches!(step, Some(s) if s <= max_step) {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    structmdc_features::atomic_write_bytes(path, kept.as_bytes())?;
    Ok(())
}

fn append_json<T: Serialize>(file: &mut std::fs::File, path: &Path, v: &T) -> Result<()> {
    let mut line = serde_json::to_string(v).map_err(|e| TrainError::data(path, e.to_string()))?;
    line.push('\n');
    // One write per record, so a kill leaves at most one partial line.
    file.write_all(line.as_bytes()).map_err(|e| TrainError::io(path, e))
}

fn open_append(path: &Path) -> Result<std::fs::File> {
    std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(|e| TrainError::io(path, e))
}

/// Reads a JSON-lines log, skipping unparsable lines.
pub fn read_log<T: for<'de> Deserialize<'de>>(path: &Path) -> Vec<T> {
    std::fs::read_to_string(path).map(|t| t.lines().filter_map(|l| serde_json::from_str(l).ok()).collect()).unwrap_or_default()
}

/// The validated steps of the run in `out` that have a saved `checkpoints/step-<N>` (so not the
/// untrained step 0), in step order, each with its checkpoint; a step validated twice (a run
/// resumed from before it) counts with its last record.
fn validated_checkpoints(out: &Path) -> Result<Vec<(PathBuf, ValRecord)>> {
    recover_checkpoints(out)?;
    let mut saved: std::collections::BTreeMap<u64, PathBuf> = list_checkpoints(out)?.into_iter().collect();
    let mut last = std::collections::BTreeMap::new();
    for r in read_log::<ValRecord>(&out.join(VAL_LOG)) {
        last.insert(r.step, r);
    }
    Ok(last.into_iter().filter_map(|(step, r)| saved.remove(&step).map(|dir| (dir, r))).collect())
}

/// The checkpoint of the run in `out` whose validation MAE (`val_log.jsonl`) is the lowest, with
/// that record; ties go to the earlier step. Only validated steps with a saved checkpoint count
/// (`validated_checkpoints`). `None` when no validated step has a checkpoint. Choosing the
/// checkpoint on held-out validation sequences (`validation_sequences`) keeps the test split out
/// of the choice.
///
/// A run that averages its weights ([`TrainConfig::weight_average_decay`]) offers two candidates a
/// step: the average (the folder) and, when its validation scored them, the raw weights (the
/// folder's [`crate::checkpoint::RAW_MODEL_FILE`], returned with a record whose `metrics` are
/// theirs); at one MAE the average wins. Why both: the average smooths the swings of a run at its
/// plateau but lags behind one still improving.
pub fn best_validation_checkpoint(out: &Path) -> Result<Option<(PathBuf, ValRecord)>> {
    let mut best: Option<(PathBuf, ValRecord, f64)> = None;
    for (dir, r) in validated_checkpoints(out)? {
        let raw = r.raw_metrics.as_ref().map(|m| {
            let record = ValRecord { metrics: Some(*m), raw_metrics: None, ..r.clone() };
            (dir.join(crate::checkpoint::RAW_MODEL_FILE), record)
        });
        for (path, r) in std::iter::once((dir.clone(), r.clone())).chain(raw) {
            let Some(mae) = r.mae_mm() else { continue };
            if mae.is_finite() && best.as_ref().is_none_or(|b| mae < b.2) {
                best = Some((path, r, mae));
            }
        }
    }
    Ok(best.map(|(path, r, _)| (path, r)))
}

/// The authors' rule for keeping a checkpoint (`src/structMDC.py`, `validate`), over validations
/// in step order: a validation becomes the best when its MAE and its RMSE, in millimetres rounded
/// to 3 decimals (ties to even, as NumPy), are both at most the best's; so ties go to the later
/// step and an improvement of one alone is not taken. Records without finite metrics never are.
/// The index of the last validation taken, `None` if none.
pub fn best_mae_rmse(records: &[ValRecord]) -> Option<usize> {
    let rounded = |r: &ValRecord| {
        let m = r.metrics.as_ref().filter(|m| m.mae_mm.is_finite() && m.rmse_mm.is_finite())?;
        Some(((m.mae_mm * 1e3).round_ties_even(), (m.rmse_mm * 1e3).round_ties_even()))
    };
    let mut best: Option<(usize, (f64, f64))> = None;
    for (i, r) in records.iter().enumerate() {
        let Some((mae, rmse)) = rounded(r) else { continue };
        if best.is_none_or(|(_, (b_mae, b_rmse))| mae <= b_mae && rmse <= b_rmse) {
            best = Some((i, (mae, rmse)));
        }
    }
    best.map(|(i, _)| i)
}

/// The checkpoint of the run in `out` that [`best_mae_rmse`] keeps among its validated steps with
/// a saved checkpoint (`validated_checkpoints`) from the run's `validation_start_step` on (read
/// from its `train_config.json`; 0 without one), with that record. `None` when none qualifies.
pub fn best_mae_rmse_checkpoint(out: &Path) -> Result<Option<(PathBuf, ValRecord)>> {
    let config = out.join(CONFIG_COPY);
    let start = match std::fs::read_to_string(&config) {
        Ok(text) => serde_json::from_str::<serde_json::Value>(&text)
            .map_err(|e| TrainError::data(&config, e.to_string()))?
            .get("validation_start_step")
            .and_then(|v| v.as_u64())
            .unwrap_or(0),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
        Err(e) => return Err(TrainError::io(&config, e)),
    };
    let mut candidates: Vec<(PathBuf, ValRecord)> = validated_checkpoints(out)?.into_iter().filter(|(_, r)| r.step >= start).collect();
    let records: Vec<ValRecord> = candidates.iter().map(|(_, r)| r.clone()).collect();
    Ok(best_mae_rmse(&records).map(|i| candidates.swap_remove(i)))
}

/// Redraws `loss_curve.png` from the logs.
pub fn redraw_loss_curve(out: &Path) -> Result<()> {
    let train: Vec<TrainRecord> = read_log(&out.join(TRAIN_LOG));
    let val: Vec<ValRecord> = read_log(&out.join(VAL_LOG));
    let series = |name: &str, f: fn(&TrainRecord) -> f64, color| Series {
        name: name.into(),
        points: train.iter().map(|r| (r.step as f64, f(r))).collect(),
        color,
    };
    // A ground-truth-supervised run has one term (the total): its curve, without the empty
    // unsupervised ones.
    let supervised = !train.is_empty() && train.iter().all(|r| r.ground_truth_l1.is_some());
    let t = if supervised {
        vec![series("ground-truth L1 (m)", |r| r.loss, TOTAL_COLOR)]
    } else {
        vec![
            series("total", |r| r.loss, TOTAL_COLOR),
            series("photometric", |r| r.photometric, PHOTOMETRIC_COLOR),
            series("sparse", |r| r.sparse, SPARSE_COLOR),
            series("smoothness", |r| r.smoothness, SMOOTHNESS_COLOR),
        ]
    };
    let averaged = val.iter().any(|r| r.raw_metrics.is_some());
    let mut v = vec![Series {
        name: if averaged { "val MAE, weight average (mm)" } else { "val MAE (mm)" }.into(),
        points: val.iter().filter_map(|r| r.mae_mm().map(|m| (r.step as f64, m))).collect(),
        color: VAL_COLOR,
    }];
    if averaged {
        v.push(Series {
            name: "val MAE, raw weights (mm)".into(),
            points: val.iter().filter_map(|r| r.raw_metrics.as_ref().map(|m| (r.step as f64, m.mae_mm))).collect(),
            color: VAL_RAW_COLOR,
        });
    }
    Ok(write_loss_curve(&out.join(LOSS_CURVE), &t, &v)?)
}

/// Test frames used for validation: all, or `max` evenly spaced ones.
pub fn validation_subset(frames: &[PreparedFrame], max: Option<usize>) -> Vec<PreparedFrame> {
    match max {
        Some(m) if m < frames.len() => (0..m).map(|i| frames[i * frames.len() / m].clone()).collect(),
        _ => frames.to_vec(),
    }
}

/// Runs the depth network on every frame, at its full prepared size or on its centre without
/// `crop_margin` pixels a side (as `structmdc eval --crop-margin` does, only those pixels
/// scored), and scores it against ground truth with the metrics crate.
#[allow(clippy::too_many_arguments)]
pub fn validate(
    model: &DepthCompletionModel,
    data: &PreparedData,
    frames: &[PreparedFrame],
    spec: &InputSpec,
    metrics: &structmdc_metrics::MetricsConfig,
    crop_margin: u32,
    device: Device,
    step: u64,
) -> Result<ValRecord> {
    let start = Instant::now();
    let mut acc = MetricsAccumulator::new();
    // Frames load on a helper thread one ahead of the network.
    let (tx, rx) = std::sync::mpsc::sync_channel(2);
    let result = std::thread::scope(|s| -> Result<()> {
        s.spawn(|| {
            for f in frames {
                if tx.send(load_val_frame(data, f, spec)).is_err() {
                    return;
                }
            }
        });
        for f in frames {
            let v = rx.recv().map_err(|_| TrainError::Loader("validation loader stopped".into()))??;
            let pred = v.input.predict_centre(crop_margin, model, device)?;
            let gt = structmdc_infer::centre_ground_truth(v.ground_truth, crop_margin);
            let m = evaluate_image(&pred, &gt.data, None, metrics)
                .map_err(|e| TrainError::data(f.path(&data.root, FileKind::GroundTruth), e.to_string()))?;
            acc.add(&m);
        }
        Ok(())
    });
    drop(rx);
    result?;
    let agg = acc.finish();
    Ok(ValRecord {
        step,
        frames: frames.len(),
        frames_without_valid_pixels: agg.images_without_valid_pixels,
        metrics: agg.mean,
        raw_metrics: None,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The depth and pose networks of `cfg` with their variable stores, on `device`, at their starting
/// weights: drawn on the CPU under the generator seeded by `cfg.seed`, depth network first, then
/// moved ([`structmdc_models::init_on_cpu`]), so that a run on a GPU starts where a CPU run with
/// the same seed starts. The generator is held while drawing, so a run beside another in one
/// process (tests, a user's program) draws the weights of a run alone.
pub fn init_networks(cfg: &TrainConfig, device: Device) -> Result<Networks> {
    let (model_cfg, pose_cfg) = (cfg.model_config(), cfg.pose_net_config());
    let ([model_vs, pose_vs], networks) = structmdc_models::init_on_cpu::<2, _>(cfg.seed as i64, device, |[depth_store, pose_store]| {
        let model = DepthCompletionModel::try_new(&depth_store.root(), &model_cfg)?;
        Ok::<_, TrainError>((model, PoseNet::new(&pose_store.root(), &pose_cfg)))
    });
    let (model, pose) = networks?;
    Ok(Networks { model_vs, model, pose_vs, pose })
}

/// A run's depth and pose networks with their variable stores ([`init_networks`]).
pub struct Networks {
    pub model_vs: VarStore,
    pub model: DepthCompletionModel,
    pub pose_vs: VarStore,
    pub pose: PoseNet,
}

/// Everything `run_training` builds before the loop (exposed for tests and benches).
pub struct Trainer {
    pub cfg: TrainConfig,
    pub device: Device,
    pub data: Arc<PreparedData>,
    pub model_vs: VarStore,
    pub model: DepthCompletionModel,
    pub pose_vs: VarStore,
    pub pose: PoseNet,
    pub adam: Adam,
    /// The depth network's weight average, when the configuration asks for one.
    pub average: Option<WeightAverage>,
    pub input: InputSpec,
    pub step: u64,
}

impl Trainer {
    /// Builds networks (seeded by `cfg.seed`) and the optimiser; loads the data lists.
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        cfg.validate()?;
        // The data as the configuration reads it (held-out sequences, the authors' training K).
        let data = cfg.open_data()?;
        if data.triplets.is_empty() {
            return Err(TrainError::data(cfg.data.join(TRAIN_TRIPLETS_FILE), "no training triplets"));
        }
        Self::with_data(cfg, data)
    }

    /// [`Self::new`] on data already opened (or none: `PreparedData::default()`, for a benchmark
    /// that feeds its own batches to [`Self::train_step`]).
    pub fn with_data(cfg: &TrainConfig, data: crate::data::PreparedData) -> Result<Self> {
        cfg.validate()?;
        let (device_name, auto) = crate::device::resolve_device_name(&cfg.device);
        if let Some(found) = auto {
            eprintln!("train: {}", found.line());
        }
        let device = parse_device(&device_name)?;
        if let Some(t) = cfg.threads {
            tch::set_num_threads(t as i32);
        }
        let data = Arc::new(data);
        if device.is_cuda() {
            // cuDNN times its convolution algorithms on the first batch of each shape and keeps
            // the fastest (crops give one shape); which one wins may differ run to run.
            tch::Cuda::cudnn_set_benchmark(!cfg.deterministic);
            if cfg.deterministic && std::env::var("NVIDIA_TF32_OVERRIDE").as_deref() != Ok("0") {
                eprintln!(
                    "train: deterministic: cuDNN benchmark off, but TF32 convolutions stay on (tch has no setter): \
                     run with NVIDIA_TF32_OVERRIDE=0 for float32 throughout (docs/gpu.md)"
                );
            }
        }
        let model_cfg = cfg.model_config();
        let Networks { mut model_vs, model, mut pose_vs, pose } = init_networks(cfg, device)?;
        if let Some(dir) = &cfg.init {
            crate::checkpoint::load_init_weights(dir, &mut model_vs, &mut pose_vs, &model_cfg)?;
        }
        if let Some(dir) = &cfg.pose_init {
            structmdc_models::load_var_store_checked(&mut pose_vs, &dir.join(crate::checkpoint::POSE_NET_FILE), "pose net")?;
        }
        // Cast in place after the starting weights are loaded (checkpoints are float32), before
        // Adam's moments are made like them.
        if cfg.precision == Precision::Float64 {
            model_vs.double();
            pose_vs.double();
        }
        let mut adam = Adam::new(&[("model.", &model_vs), ("pose_net.", &pose_vs)], cfg.adam);
        adam.scale_lr("pose_net.", cfg.pose_lr_scale);
        adam.scale_lr(&format!("model.{}.", structmdc_models::MDR_PREFIX), cfg.mdr_lr_scale);
        // The average starts at the starting weights, in the training precision.
        let average = cfg.weight_average_decay.map(|d| WeightAverage::new(&model_vs, d));
        Ok(Trainer { cfg: cfg.clone(), device, data, model_vs, model, pose_vs, pose, adam, average, input: cfg.input_spec(), step: 0 })
    }

    pub fn state(&self) -> TrainState {
        TrainState {
            step: self.step,
            next_batch: self.step,
            seed: self.cfg.seed,
            model: self.model.config().clone(),
            pose_net: self.cfg.pose_net_config(),
            config: self.cfg.clone(),
        }
    }

    pub fn loader_spec(&self) -> LoaderSpec {
        LoaderSpec {
            data: Arc::clone(&self.data),
            batch_size: self.cfg.batch_size,
            crop: self.cfg.crop,
            input: self.input,
            augment: self.cfg.augment.clone(),
            seed: self.cfg.seed,
            ground_truth: self.cfg.supervision == Supervision::GroundTruth,
            true_poses: self.cfg.pose_source == PoseSource::GroundTruth || self.cfg.supervision == Supervision::PoseRegression,
            pose_full_frames: self.cfg.pose_input == PoseInput::FullFrame && self.runs_pose_network(),
        }
    }

    /// Restores a checkpoint folder.
    pub fn load(&mut self, dir: &Path) -> Result<TrainState> {
        let model_cfg = self.model.config().clone();
        let state =
            load_training_checkpoint(dir, &mut self.model_vs, &mut self.pose_vs, &mut self.adam, &model_cfg, self.average.as_mut())?;
        if state.seed != self.cfg.seed {
            return Err(TrainError::checkpoint(dir, format!("seed {} differs from the configuration's {}", state.seed, self.cfg.seed)));
        }
        self.step = state.step;
        Ok(state)
    }

    /// One optimiser step on `batch`; returns its record. The step reads the device once: the
    /// record's values together (`structmdc_models::host::read_scalars`), after the backward pass
    /// and before Adam's update, which a non-finite loss stops (`tests/host_reads.rs` counts it).
    pub fn train_step(&mut self, batch: &crate::loader::Batch, load_start: Instant) -> Result<TrainRecord> {
        let t = batch.to_tensors(self.device, self.cfg.precision.kind());
        let loading_s = load_start.elapsed().as_secs_f64();
        let lr = self.cfg.lr_at(self.step, self.data.triplets.len());
        let t0 = Instant::now();
        if self.cfg.supervision == Supervision::PoseOnMesh {
            return self.pose_on_mesh_step(batch, &t, lr, loading_s, t0);
        }
        if self.cfg.supervision == Supervision::PoseRegression {
            return self.pose_regression_step(batch, &t, lr, loading_s, t0);
        }
        let validity = structmdc_infer::network_validity(&self.input, &t.input_depth, &t.input_validity)?;
        let depth = self.model.try_forward(&t.image, &t.input_depth, &validity, &t.k)?;
        if self.cfg.supervision == Supervision::GroundTruth {
            return self.ground_truth_step(batch, &t, &depth, lr, loading_s, t0);
        }
        let (pose_prev, pose_next) = match &t.true_poses {
            Some((prev, next)) => (prev.shallow_clone(), next.shallow_clone()),
            None => self.predicted_poses(&t),
        };
        let terms = unsupervised_objective(&t, &depth, &pose_prev, &pose_next, &self.cfg.loss)?;
        let forward_s = self.seconds_since(t0);
        let backward_s = self.backward(&terms.total);
        // The step's one host read: the loss and every term of its record.
        let v = terms.to_host()?;
        let optimizer_s = self.update(v.total, lr)?;
        Ok(TrainRecord {
            step: self.step,
            epoch: self.epoch(),
            lr,
            loss: v.total,
            photometric: v.photometric,
            color: v.color,
            structure: v.structure,
            sparse: v.sparse,
            smoothness: v.smoothness,
            feature_pixels: v.feature_pixels,
            outliers_removed: v.outliers_removed,
            valid_fraction: v.valid_fraction,
            features_kept: batch.features_kept,
            features_removed: batch.features_removed,
            ground_truth_l1: None,
            time: StepTimes { loading_s, forward_s, backward_s, optimizer_s, worker_build_s: batch.build_seconds },
        })
    }

    /// Whether a step runs the pose network (the poses of the photometric loss or of the pose-only
    /// supervisions).
    fn runs_pose_network(&self) -> bool {
        match self.cfg.supervision {
            Supervision::PoseOnMesh | Supervision::PoseRegression => true,
            Supervision::GroundTruth => false,
            Supervision::Unsupervised => self.cfg.pose_source == PoseSource::Network,
        }
    }

    /// The pose network's `(T_{t-k <- t}, T_{t+k <- t})` for a batch, in training mode, from the
    /// crops or the whole frames (`pose_input`).
    fn predicted_poses(&self, t: &crate::loader::BatchTensors) -> (tch::Tensor, tch::Tensor) {
        let [image, prev, next] = match &t.pose_frames {
            Some([image, prev, next]) => [image, prev, next],
            None => [&t.image, &t.image_prev, &t.image_next],
        };
        match self.cfg.pose_pairs {
            PosePairs::Separate => (self.pose.forward_t(image, prev, true), self.pose.forward_t(image, next, true)),
            PosePairs::Joint => {
                let b = image.size()[0];
                let targets = tch::Tensor::cat(&[image, image], 0);
                let sources = tch::Tensor::cat(&[prev, next], 0);
                let both = self.pose.forward_t(&targets, &sources, true);
                (both.narrow(0, 0, b), both.narrow(0, b, b))
            }
        }
    }

    /// Seconds since `start`, once the device has done the work queued since (on CUDA the host
    /// runs ahead of the kernels it launches).
    fn seconds_since(&self, start: Instant) -> f64 {
        structmdc_models::host::synchronize(self.device);
        start.elapsed().as_secs_f64()
    }

    /// Backpropagates `total` into fresh gradients: its seconds.
    fn backward(&mut self, total: &tch::Tensor) -> f64 {
        let start = Instant::now();
        self.adam.zero_grad();
        total.backward();
        self.seconds_since(start)
    }

    /// Refuses a non-finite `loss` (the value of the total just backpropagated, read with the
    /// step's record) before Adam touches the weights, else steps Adam: its seconds.
    fn update(&mut self, loss: f64, lr: f64) -> Result<f64> {
        if !loss.is_finite() {
            return Err(TrainError::Diverged { step: self.step, loss });
        }
        let start = Instant::now();
        self.adam.step(lr);
        self.step += 1;
        if let Some(avg) = &mut self.average {
            avg.update(&self.model_vs, self.step);
        }
        let optimizer_s = self.seconds_since(start);
        Ok(optimizer_s)
    }

    /// Epochs done after `self.step` steps.
    fn epoch(&self) -> f64 {
        self.step as f64 * self.cfg.batch_size as f64 / self.data.triplets.len().max(1) as f64
    }

    /// [`Self::train_step`] under [`Supervision::PoseOnMesh`]: the photometric term of the pose
    /// network's poses with the input mesh depth as the target's depth, over the pixels that have
    /// mesh depth (and reproject into the source, when `loss.mask_photometric`).
    fn pose_on_mesh_step(
        &mut self,
        batch: &crate::loader::Batch,
        t: &crate::loader::BatchTensors,
        lr: f64,
        loading_s: f64,
        t0: Instant,
    ) -> Result<TrainRecord> {
        let (pose_prev, pose_next) = self.predicted_poses(t);
        let depth = &t.input_depth;
        let has_mesh = depth.gt(0.0).to_kind(depth.kind());
        let neighbours = [
            Neighbour { image: &t.image_prev, pose_target_to_source: &pose_prev },
            Neighbour { image: &t.image_next, pose_target_to_source: &pose_next },
        ];
        let p = structmdc_losses::neighbour_photometric(&t.image, depth, &neighbours, &t.k, Some(&has_mesh), &self.cfg.loss)?;
        let forward_s = self.seconds_since(t0);
        let backward_s = self.backward(&p.weighted);
        // The step's one host read.
        let [loss, color, structure, valid_fraction] =
            read_scalars([&p.weighted, &p.color, &p.structure, &has_mesh.mean(tch::Kind::Float)])?;
        let optimizer_s = self.update(loss, lr)?;
        let time = StepTimes { loading_s, forward_s, backward_s, optimizer_s, worker_build_s: batch.build_seconds };
        Ok(TrainRecord { photometric: loss, color, structure, valid_fraction, ..self.record_without_terms(batch, lr, loss, time) })
    }

    /// [`Self::train_step`] under [`Supervision::PoseRegression`]: L1 between the pose network's
    /// `[R | t]` and the true one, over both pairs. The record's `loss` is that L1.
    fn pose_regression_step(
        &mut self,
        batch: &crate::loader::Batch,
        t: &crate::loader::BatchTensors,
        lr: f64,
        loading_s: f64,
        t0: Instant,
    ) -> Result<TrainRecord> {
        let (true_prev, true_next) = t
            .true_poses
            .as_ref()
            .ok_or_else(|| TrainError::Loader("pose-regression supervision, but the batch has no true poses".into()))?;
        let (pose_prev, pose_next) = self.predicted_poses(t);
        let top = |m: &tch::Tensor| m.narrow(1, 0, 3);
        let l1 = |p: &tch::Tensor, q: &tch::Tensor| (top(p) - top(q)).abs().mean(p.kind());
        let total = (l1(&pose_prev, true_prev) + l1(&pose_next, true_next)) * 0.5;
        let forward_s = self.seconds_since(t0);
        let backward_s = self.backward(&total);
        let [loss] = read_scalars([&total])?;
        let optimizer_s = self.update(loss, lr)?;
        let time = StepTimes { loading_s, forward_s, backward_s, optimizer_s, worker_build_s: batch.build_seconds };
        Ok(self.record_without_terms(batch, lr, loss, time))
    }

    /// A step's record with the unsupervised objective's terms at 0, for the steps that do not
    /// compute them.
    fn record_without_terms(&self, batch: &crate::loader::Batch, lr: f64, loss: f64, time: StepTimes) -> TrainRecord {
        TrainRecord {
            step: self.step,
            epoch: self.epoch(),
            lr,
            loss,
            photometric: 0.0,
            color: 0.0,
            structure: 0.0,
            sparse: 0.0,
            smoothness: 0.0,
            feature_pixels: 0,
            outliers_removed: 0,
            valid_fraction: 0.0,
            features_kept: batch.features_kept,
            features_removed: batch.features_removed,
            ground_truth_l1: None,
            time,
        }
    }

    /// The rest of [`Self::train_step`] under [`Supervision::GroundTruth`]: L1 to the ground truth
    /// over the pixels that have it, no pose network.
    fn ground_truth_step(
        &mut self,
        batch: &crate::loader::Batch,
        t: &crate::loader::BatchTensors,
        depth: &tch::Tensor,
        lr: f64,
        loading_s: f64,
        t0: Instant,
    ) -> Result<TrainRecord> {
        let gt = t
            .ground_truth
            .as_ref()
            .ok_or_else(|| TrainError::Loader("ground-truth supervision, but the batch has no ground truth".into()))?;
        let has_gt = gt.gt(0.0).to_kind(depth.kind());
        let total = sparse_depth_loss(depth, gt, &has_gt)?;
        let forward_s = self.seconds_since(t0);
        let backward_s = self.backward(&total);
        // The step's one host read.
        let [loss, valid_fraction] = read_scalars([&total, &has_gt.mean(tch::Kind::Float)])?;
        let optimizer_s = self.update(loss, lr)?;
        let time = StepTimes { loading_s, forward_s, backward_s, optimizer_s, worker_build_s: batch.build_seconds };
        Ok(TrainRecord { valid_fraction, ground_truth_l1: Some(loss), ..self.record_without_terms(batch, lr, loss, time) })
    }
}

/// The paper's objective (Eq. 10) on a batch: the photometric terms against both neighbours under
/// the given target-to-source poses, the sparse term at the batch's validity pixels, smoothness.
pub(crate) fn unsupervised_objective(
    t: &crate::loader::BatchTensors,
    depth: &tch::Tensor,
    pose_prev: &tch::Tensor,
    pose_next: &tch::Tensor,
    loss: &structmdc_losses::LossConfig,
) -> Result<structmdc_losses::LossTerms> {
    let neighbours = [
        Neighbour { image: &t.image_prev, pose_target_to_source: pose_prev },
        Neighbour { image: &t.image_next, pose_target_to_source: pose_next },
    ];
    let inputs = LossInputs {
        image: &t.image,
        depth,
        sparse_depth: &t.sparse_depth,
        validity: Some(&t.sparse_validity),
        intrinsics: &t.k,
        neighbours: &neighbours,
    };
    Ok(total_loss(&inputs, loss)?)
}

/// Refuses an output folder that would overwrite an input (the prepared data, the `--init`
/// checkpoint) or that holds another run, unless resuming it or `--force` was given.
fn check_run_folder(cfg: &TrainConfig, o: &TrainOverrides) -> Result<()> {
    let out = &cfg.out;
    let mut inputs: Vec<(&str, &Path)> = vec![("prepared data", cfg.data.as_path())];
    if let Some(i) = &cfg.init {
        inputs.push(("--init checkpoint", i.as_path()));
    }
    if let Some(i) = &cfg.pose_init {
        inputs.push(("pose_init checkpoint", i.as_path()));
    }
    structmdc_features::refuse_output_over_inputs(out, &inputs).map_err(|e| TrainError::Config(e.to_string()))?;
    let holds_run = [CHECKPOINTS_DIR, TRAIN_LOG, VAL_LOG].iter().any(|f| out.join(f).exists());
    if holds_run && !o.resume && !o.force {
        return Err(TrainError::Config(format!(
            "{} already holds a training run (checkpoints or logs): pass --resume to continue it, --force to replace it, or another --out",
            out.display()
        )));
    }
    Ok(())
}

/// Fails when the crop is larger than the training images (checked on the first triplet's target).
fn check_crop_fits(data: &PreparedData, crop: [u32; 2]) -> Result<()> {
    let Some(t) = data.triplets.first() else { return Ok(()) };
    let path = t.target.path(&data.root, FileKind::Image);
    let (w, h) = image::image_dimensions(&path).map_err(|e| TrainError::data(&path, e.to_string()))?;
    if crop[0] > h || crop[1] > w {
        return Err(TrainError::Config(format!(
            "crop {}x{} (height x width) is larger than the training images ({h}x{w}, {})",
            crop[0],
            crop[1],
            path.display()
        )));
    }
    Ok(())
}

/// Trains as configured (with the overrides applied): see the crate docs for what is written.
pub fn run_training(cfg: &TrainConfig, overrides: &TrainOverrides) -> Result<TrainReport> {
    let as_configured = cfg;
    let cfg = cfg.with_overrides(overrides)?;
    let run_start = Instant::now();
    let out = cfg.out.clone();
    check_run_folder(&cfg, overrides)?;
    // Everything that can be checked is checked before the first file is written.
    let mut tr = Trainer::new(&cfg)?;
    check_crop_fits(&tr.data, cfg.crop)?;
    let triplets = tr.data.triplets.len();
    let total_steps = cfg.total_steps(triplets);
    // The checkpoint to resume, and what this configuration changes in it: refused before any
    // file is written when a change shapes training (train_config.json must describe the weights).
    let resume_from = if overrides.resume {
        let dir = latest_checkpoint(&out)?
            .ok_or_else(|| TrainError::checkpoint(out.join("checkpoints"), "--resume given but there is no checkpoint"))?;
        let state = read_state(&dir)?;
        let check = check_resume(&state.config, &cfg, state.step, triplets);
        if !check.refused.is_empty() {
            return Err(TrainError::ResumeConfigChanged { out: out.clone(), checkpoint: dir, changes: check.refused });
        }
        Some((dir, check.accepted))
    } else {
        None
    };
    if !overrides.resume && overrides.force {
        for f in [CHECKPOINTS_DIR, TRAIN_LOG, VAL_LOG] {
            let p = out.join(f);
            if p.is_dir() {
                std::fs::remove_dir_all(&p).map_err(|e| TrainError::io(&p, e))?;
            }
        }
    }
    std::fs::create_dir_all(&out).map_err(|e| TrainError::io(&out, e))?;

    let mut final_checkpoint = None;
    let mut resumed = None;
    if let Some((dir, changes)) = resume_from {
        tr.load(&dir)?;
        truncate_log(&out.join(TRAIN_LOG), tr.step)?;
        truncate_log(&out.join(VAL_LOG), tr.step)?;
        // Resumes after the checkpoint's step (of a `latest` set back by hand) are not in these weights.
        truncate_log(&out.join(RESUME_LOG), tr.step)?;
        let checkpoint = dir.strip_prefix(&out).unwrap_or(&dir).to_path_buf();
        let record = ResumeRecord { step: tr.step, checkpoint, changes };
        append_json(&mut open_append(&out.join(RESUME_LOG))?, &out.join(RESUME_LOG), &record)?;
        if !record.changes.is_empty() {
            eprintln!(
                "train: resuming {} at step {} with {} (recorded in {RESUME_LOG})",
                out.display(),
                tr.step,
                crate::resume::describe(&record.changes)
            );
        }
        final_checkpoint = Some(dir);
        resumed = Some(record);
    } else {
        // A fresh run starts fresh logs and has not been resumed.
        for f in [TRAIN_LOG, VAL_LOG] {
            structmdc_features::atomic_write_bytes(out.join(f), b"")?;
        }
        let p = out.join(RESUME_LOG);
        if p.exists() {
            std::fs::remove_file(&p).map_err(|e| TrainError::io(&p, e))?;
        }
    }
    // Rewritten on every start: after an accepted resume it holds the changed (non-shaping) fields.
    let json = serde_json::to_string_pretty(&cfg).map_err(|e| TrainError::Config(e.to_string()))?;
    structmdc_features::atomic_write_bytes(out.join(CONFIG_COPY), (json + "\n").as_bytes())?;

    let val_frames = validation_subset(&tr.data.test_frames, cfg.val_max_frames);
    let mut train_log = open_append(&out.join(TRAIN_LOG))?;
    let mut val_log = open_append(&out.join(VAL_LOG))?;
    let mut validations = Vec::new();
    let start_step = tr.step;
    let do_validate = |tr: &mut Trainer, validations: &mut Vec<ValRecord>, val_log: &mut std::fs::File| -> Result<()> {
        if val_frames.is_empty() {
            return Ok(());
        }
        let Trainer { model, model_vs, data, input, device, step, average, .. } = tr;
        let run = || validate(model, data, &val_frames, input, &cfg.metrics, cfg.val_crop_margin, *device, *step);
        let r = match average {
            None => run()?,
            Some(avg) => {
                let raw = run()?;
                let mut r = avg.with_average_in(model_vs, run)?;
                r.raw_metrics = raw.metrics;
                r.seconds += raw.seconds;
                r
            }
        };
        append_json(val_log, &out.join(VAL_LOG), &r)?;
        validations.push(r);
        Ok(())
    };
    if start_step == 0 && cfg.validate_at_start {
        do_validate(&mut tr, &mut validations, &mut val_log)?;
    }

    let bar = if cfg.progress { ProgressBar::new(total_steps) } else { ProgressBar::hidden() };
    if !cfg.progress {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {per_sec} eta {eta} {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(start_step);

    let mut loader =
        (start_step < total_steps).then(|| Loader::start(tr.loader_spec(), start_step, cfg.loader_threads, cfg.prefetch_batches));
    let (mut first, mut last) = (None, None);
    let mut sums = StepTimes::default();
    // The busy seconds of this run's steps after its first, for the schedule estimate.
    let (mut first_busy, mut later_busy) = (0.0, 0.0);
    while tr.step < total_steps {
        let load_start = Instant::now();
        let batch = loader.as_mut().ok_or_else(|| TrainError::Loader("no loader".into()))?.next_batch()?;
        let rec = tr.train_step(&batch, load_start)?;
        append_json(&mut train_log, &out.join(TRAIN_LOG), &rec)?;
        sums.loading_s += rec.time.loading_s;
        sums.forward_s += rec.time.forward_s;
        sums.backward_s += rec.time.backward_s;
        sums.optimizer_s += rec.time.optimizer_s;
        sums.worker_build_s += rec.time.worker_build_s;
        let busy = rec.time.loading_s + rec.time.forward_s + rec.time.backward_s + rec.time.optimizer_s;
        let done = tr.step - start_step;
        if done == 1 {
            first_busy = busy;
        } else {
            later_busy += busy;
        }
        if done == crate::device::ESTIMATE_AFTER_STEPS.min(total_steps - start_step) {
            let per_step = if done > 1 { later_busy / (done - 1) as f64 } else { first_busy };
            let schedule_steps = as_configured.total_steps(triplets);
            let schedule = match (as_configured.steps, as_configured.epochs) {
                (None, Some(e)) => format!("{e} epochs = {schedule_steps} steps of batch {}", as_configured.batch_size),
                _ => format!("{schedule_steps} steps"),
            };
            let device = structmdc_models::device_name(tr.device);
            let line = crate::device::schedule_estimate(per_step, &device, &schedule, schedule_steps, start_step, total_steps);
            bar.suspend(|| eprintln!("train: {line}"));
        }
        bar.set_message(format!(
            "loss {:.4} photo {:.4} sparse {:.4} smooth {:.4} lr {:.1e}",
            rec.loss, rec.photometric, rec.sparse, rec.smoothness, rec.lr
        ));
        bar.set_position(tr.step);
        if first.is_none() {
            first = Some(rec.clone());
        }
        last = Some(rec);
        let at_end = tr.step == total_steps;
        let periodic = cfg.validate_every > 0 && tr.step % cfg.validate_every == 0 && tr.step >= cfg.validation_start_step;
        if periodic || at_end {
            do_validate(&mut tr, &mut validations, &mut val_log)?;
        }
        if (cfg.checkpoint_every > 0 && tr.step % cfg.checkpoint_every == 0) || at_end {
            let state = tr.state();
            final_checkpoint = Some(save_training_checkpoint(&out, &state, &tr.model_vs, &tr.pose_vs, &tr.adam, tr.average.as_mut())?);
            redraw_loss_curve(&out)?;
            if !cfg.progress {
                // No bar (several trainings share the terminal): one line a checkpoint instead.
                eprintln!("train: {} step {}/{total_steps}, checkpoint saved", out.display(), tr.step);
            }
        }
    }
    drop(loader);
    bar.finish_and_clear();
    redraw_loss_curve(&out)?;
    let steps_run = tr.step - start_step;
    let n = steps_run.max(1) as f64;
    Ok(TrainReport {
        out: out.clone(),
        variant: cfg.variant.name().to_string(),
        device: structmdc_models::device_name(tr.device),
        start_step,
        final_step: tr.step,
        total_steps,
        triplets,
        trainable_parameters: tr.adam.sizes().1,
        final_checkpoint,
        resumed,
        validations,
        first,
        last,
        // Training time only (validation and checkpoints excluded).
        steps_per_second: {
            let busy = sums.loading_s + sums.forward_s + sums.backward_s + sums.optimizer_s;
            if busy > 0.0 {
                steps_run as f64 / busy
            } else {
                0.0
            }
        },
        mean_times: StepTimes {
            loading_s: sums.loading_s / n,
            forward_s: sums.forward_s / n,
            backward_s: sums.backward_s / n,
            optimizer_s: sums.optimizer_s / n,
            worker_build_s: sums.worker_build_s / n,
        },
        seconds: run_start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use structmdc_metrics::DepthErrors;

    fn record(step: u64, errors: Option<(f64, f64)>) -> ValRecord {
        let metrics = errors.map(|(mae_mm, rmse_mm)| DepthErrors {
            mae_mm,
            rmse_mm,
            imae_per_km: 0.0,
            irmse_per_km: 0.0,
            delta_1_05: 0.0,
            delta_1_10: 0.0,
            delta_1_25: 0.0,
            delta_1_25_2: 0.0,
            delta_1_25_3: 0.0,
        });
        ValRecord { step, frames: 1, frames_without_valid_pixels: 0, metrics, raw_metrics: None, seconds: 0.0 }
    }

    /// The authors' rule on a hand-made validation log (MAE, RMSE in mm).
    #[test]
    fn best_mae_rmse_takes_both_at_most_the_best_after_rounding_ties_to_the_later_step() {
        let log = [
            record(5000, Some((500.0, 800.0))),
            // RMSE 0.0001 mm worse: equal at 3 decimals, so taken (MAE better).
            record(6000, Some((400.0, 800.0001))),
            // A far better MAE alone is not taken.
            record(7000, Some((300.0, 900.0))),
            // MAE 0.0004 mm worse, equal when rounded; RMSE better: taken.
            record(8000, Some((400.0004, 799.0))),
            // RMSE 0.0006 mm worse rounds to 799.001 > 799.000: not taken.
            record(9000, Some((399.0, 799.0006))),
            record(10000, None),
            record(11000, Some((f64::NAN, 1.0))),
        ];
        assert_eq!(best_mae_rmse(&log), Some(3));
        assert_eq!(best_mae_rmse(&log[..3]), Some(1));
        // An exact tie goes to the later step.
        assert_eq!(best_mae_rmse(&[record(1, Some((1.0, 2.0))), record(2, Some((1.0, 2.0)))]), Some(1));
        assert_eq!(best_mae_rmse(&log[5..]), None, "no finite metrics");
        assert_eq!(best_mae_rmse(&[]), None);
    }
}
