//! The training configuration (`configs/*.json`) and the command-line overrides.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use structmdc_features::FeatureBudget;
use structmdc_infer::InputSpec;
use structmdc_losses::LossConfig;
use structmdc_mesh::MeshConfig;
use structmdc_metrics::MetricsConfig;
use structmdc_models::{ModelConfig, PoseNetConfig, Variant};
use structmdc_raster::FillMode;

use crate::error::{Result, TrainError};

/// Which unit the learning-rate schedule's boundaries are counted in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ScheduleUnit {
    /// Optimiser steps (batches).
    Steps,
    /// Passes over the training triplets (fractional: epoch of step `s` is `s * batch / triplets`).
    #[default]
    Epochs,
}

/// The floating-point kind training computes in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// Single precision (libtorch's and the authors' default).
    #[default]
    Float32,
    /// Double precision throughout (weights, Adam's moments, batches, losses): a check of the
    /// arithmetic rather than a way to train. Adam's first steps are close to `lr * sign(g)`, so
    /// in float32 a gradient entry within rounding of 0 can move its weight by `2 lr` one way or
    /// the other; in float64 no gradient is that close to 0, and two implementations of one loop
    /// agree step after step (`crates/cli/tests/training_step.rs`). About twice as slow.
    Float64,
}

impl Precision {
    pub fn kind(self) -> tch::Kind {
        match self {
            Precision::Float32 => tch::Kind::Float,
            Precision::Float64 => tch::Kind::Double,
        }
    }
}

/// Network sizes: the paper's, or a small network of the same topology for tests and CPU runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ModelSize {
    #[default]
    Paper,
    Tiny,
}

/// Adam's constants (paper: beta 0.9, 0.999; PyTorch's eps 1e-8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdamConfig {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self { beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// Training-time augmentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentConfig {
    /// Random crop of `crop` size (same window for the three frames of a triplet); off: the
    /// centre crop (or the whole image when `crop` equals the image size).
    pub random_crop: bool,
    /// Probability that a sample loses some of its features (paper: half of the samples).
    pub feature_removal_probability: f64,
    /// Fraction of the features removed from such a sample, drawn uniformly in this range
    /// (paper: 30-60%).
    pub feature_removal_fraction: [f64; 2],
    /// Where random crops fall (the authors' `--augmentation_random_crop_type`; their VOID, NYUv2
    /// and PLAD scripts: horizontal, vertical, anchored). See [`crate::data::authors_crop`].
    pub crop_types: Vec<CropType>,
}

/// One of the authors' crop types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CropType {
    /// A random column.
    Horizontal,
    /// A random row, on 30% of the samples.
    Vertical,
    /// Random positions only at anchors (left / centre / right, centre / bottom).
    Anchored,
    /// Always the bottom rows.
    Bottom,
}

impl Default for AugmentConfig {
    fn default() -> Self {
        Self {
            random_crop: true,
            feature_removal_probability: 0.5,
            feature_removal_fraction: [0.3, 0.6],
            crop_types: vec![CropType::Horizontal, CropType::Vertical, CropType::Anchored],
        }
    }
}

/// What the depth network is trained against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Supervision {
    /// The paper's unsupervised objective: photometric consistency with the pose network's poses,
    /// sparse feature depth and smoothness (`structmdc-losses`' `total_loss`).
    #[default]
    Unsupervised,
    /// An upper bound: L1 to the target frame's ground-truth depth (`ground_truth/<ts>.png`, 0 = no
    /// depth), averaged over the pixels that have it (per image, then over the batch); the pose
    /// network is not run. Network, crops, augmentation, steps and learning rates stay the same.
    GroundTruth,
    /// A warm-up for the pose network alone: the photometric term with the input mesh depth
    /// standing in for the predicted depth (pixels without mesh depth left out). The depth
    /// network is neither run nor changed; needs a variant with mesh depth (P+L+M, P+L+M+R). Its
    /// checkpoint starts another run's pose network through [`TrainConfig::pose_init`]: a pose
    /// step costs a tenth of a depth step, and the pose network needs thousands of them
    /// (docs/results/ablation-synth-small.md).
    PoseOnMesh,
    /// A diagnostic, not a row: the pose network alone, regressed onto the data set's true relative
    /// poses (L1 over the twelve entries of `[R | t]`, t in metres). If it cannot learn the poses
    /// from them, its inputs or architecture are at fault rather than the photometric signal's path
    /// to it. The depth network is neither run nor changed.
    PoseRegression,
}

/// Where the photometric loss's relative poses come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PoseSource {
    /// The pose network, trained with the depth network (the paper).
    #[default]
    Network,
    /// The data set's own relative poses, from the prepared layout's `absolute_pose/` (VOID ships
    /// its VIO poses, synthetic data its true ones); the pose network is not run. Not the paper's: a
    /// row of its own in `configs/synth-small.json`'s ablation, and a diagnostic of whether the depth
    /// network learns from the photometric loss when the poses are right.
    GroundTruth,
}

/// What the pose network sees of a training triplet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PoseInput {
    /// The training crop, as the depth network and the loss see it (the authors').
    #[default]
    Crop,
    /// The whole frames, while the depth network and the loss take the crop: a pose is the same
    /// for any crop of a frame, and the whole frame shows more of the motion. Not the authors'. On
    /// the VOID-like benchmark the pose network regressed onto the true poses learns them from
    /// whole 160x120 frames and not from 96x128 crops (docs/results/benchmark-signal.md).
    FullFrame,
}

/// How the pose network's batch norm sees the two pairs (I_t, I_{t-k}) and (I_t, I_{t+k}) of a
/// training batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PosePairs {
    /// Both pairs in one forward pass of 2B samples, so batch norm's statistics come from 2B
    /// samples. At small crops the decoder's last maps are 1x1, and with B = 4 separate passes
    /// normalise each channel over 4 numbers; on the CPU ablation that held the pose network at
    /// the identity (docs/results/ablation-synth-small.md).
    #[default]
    Joint,
    /// One pass per pair, as the authors' training does (statistics over B samples each).
    Separate,
}

/// Everything a training run needs. Serialised verbatim into every checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Free text: where the configuration comes from (the released configs name the authors'
    /// script they follow). Not read by the training.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comment: Option<String>,
    /// The prepared layout (`docs/prepared-layout.md`); relative paths are taken from the working
    /// directory.
    pub data: PathBuf,
    /// Where checkpoints, logs and the loss curve go.
    #[serde(default = "default_out")]
    pub out: PathBuf,
    pub variant: Variant,
    /// Paper-size or tiny network (ignored when `model` is given).
    #[serde(default)]
    pub model_size: ModelSize,
    /// A full model configuration; its `variant` is replaced by `variant`.
    #[serde(default)]
    pub model: Option<ModelConfig>,
    #[serde(default)]
    pub pose_net: Option<PoseNetConfig>,
    /// Length of the run: exactly one of `steps` and `epochs`.
    #[serde(default)]
    pub steps: Option<u64>,
    #[serde(default)]
    pub epochs: Option<f64>,
    pub batch_size: usize,
    /// Crop `[height, width]` (paper: 448x608 for VOID and NYUv2, 720x1280 for PLAD).
    pub crop: [u32; 2],
    /// `[[boundary, lr], ...]`: from each boundary (in `schedule_unit`) on, that learning rate.
    /// The first boundary must be 0. Paper: `[[0, 1e-4], [20, 5e-5]]` epochs.
    pub lr_schedule: Vec<[f64; 2]>,
    #[serde(default)]
    pub schedule_unit: ScheduleUnit,
    #[serde(default)]
    pub adam: AdamConfig,
    /// Loss weights and outlier removal (paper weights by default).
    #[serde(default)]
    pub loss: LossConfig,
    /// Unsupervised (the paper's losses, default) or supervised by ground truth (`"ground-truth"`).
    #[serde(default)]
    pub supervision: Supervision,
    #[serde(default)]
    pub augment: AugmentConfig,
    /// Which of a frame's ranked features the variant gets (the paper: 150; P takes points only).
    #[serde(default)]
    pub budget: FeatureBudget,
    /// Where the photometric loss's poses come from (the pose network unless diagnosing).
    #[serde(default)]
    pub pose_source: PoseSource,
    /// One forward pass of the pose network for both neighbours (the default) or one per neighbour.
    #[serde(default)]
    pub pose_pairs: PosePairs,
    /// The training crop (the default) or the whole frames into the pose network.
    #[serde(default)]
    pub pose_input: PoseInput,
    /// The pose network's learning rate relative to the depth network's (1: one rate for both, as
    /// the authors train).
    #[serde(default = "one")]
    pub pose_lr_scale: f64,
    /// The mesh depth refinement module's (P+L+M+R's front end) learning rate relative to the rest
    /// of the depth network's (1: one rate, as the authors train). Below 1 keeps MDR near the
    /// authors' 1e-4 when the rest trains faster: at 1e-3 its tanh output saturates in one seed of
    /// two and carries no depth (docs/results/ablation-synth-small.md).
    #[serde(default = "one")]
    pub mdr_lr_scale: f64,
    /// Validate and checkpoint an exponential moving average of the depth network's weights with
    /// this decay per step (`None`, the default: the raw weights, as the authors do). A
    /// checkpoint's `model.safetensors` then holds the average and `model_raw.safetensors` the
    /// weights the optimiser steps ([`crate::average`]); `val_log.jsonl` scores both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight_average_decay: Option<f64>,
    /// Sequences held out of training for validation: their triplets are not trained on and
    /// validation scores their frames instead of `test_frames.txt`, so choices (steps, learning
    /// rates) are made without looking at the test split. Empty: validate on `test_frames.txt`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub validation_sequences: Vec<String>,
    /// Structural-sketch settings used when the loader recomputes mesh depth.
    #[serde(default)]
    pub mesh: MeshConfig,
    #[serde(default)]
    pub fill_mode: FillMode,
    /// Validation metric settings (ground-truth range; paper: 0.2-5.0 m).
    #[serde(default)]
    pub metrics: MetricsConfig,
    /// Steps between checkpoints (0: only the final one).
    pub checkpoint_every: u64,
    /// Steps between validations (0: only before and after training).
    pub validate_every: u64,
    /// Validate on at most this many test frames (evenly spaced over the list); `None`: all.
    #[serde(default)]
    pub val_max_frames: Option<usize>,
    /// Also validate before the first step (the step-0 reference).
    #[serde(default = "yes")]
    pub validate_at_start: bool,
    /// No periodic validation before this step, and `best-mae-rmse` counts only validations from
    /// it on (the authors' `validation_start_step`: 5000 in their scripts). The validations before
    /// the first step (`validate_at_start`) and at the end still run. 0 (the default): from the start.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub validation_start_step: u64,
    /// Validation scores the centre without this many pixels on each side, the network running on
    /// it (K shifted), as `structmdc eval --crop-margin` does; 0 (the default): the whole frame.
    /// Evaluate with the same margin the run validated with.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub val_crop_margin: u32,
    pub seed: u64,
    /// libtorch intra-op threads (`None`: libtorch's default).
    #[serde(default)]
    pub threads: Option<usize>,
    /// Data-loading worker threads.
    #[serde(default = "default_loader_threads")]
    pub loader_threads: usize,
    /// Batches loaded ahead of the training thread.
    #[serde(default = "default_prefetch")]
    pub prefetch_batches: usize,
    /// "auto" (the shipped configurations': CUDA where the binary has it and sees a GPU, else the
    /// CPU; [`crate::device::AutoDevice`]), "cpu", "cuda" or "cuda:N". Left out: "cpu".
    #[serde(default = "default_device")]
    pub device: String,
    /// On CUDA, pick convolution algorithms reproducibly: cuDNN's benchmark mode (on by default:
    /// it times the algorithms for each input shape and keeps the fastest, which can differ run to
    /// run) is turned off. tch has no setter for libtorch's deterministic-algorithms flag or for
    /// TF32; set `NVIDIA_TF32_OVERRIDE=0` in the environment to keep TF32 off (docs/gpu.md). No
    /// effect on the CPU, which is bit-reproducible at a thread count anyway. Default false.
    #[serde(default)]
    pub deterministic: bool,
    /// Draw the indicatif progress bar (hidden anyway when stderr is not a terminal); off, a line on
    /// stderr at each checkpoint instead (the ablation's seeds trained at once share one terminal).
    #[serde(default = "yes")]
    pub progress: bool,
    /// Start from the weights of this checkpoint folder (`structmdc import`'s output or a training
    /// step folder) instead of a random initialisation; its `config.json` fixes the network
    /// (`model` is replaced by it), and its `pose_net.safetensors`, when present, starts the pose
    /// network. Fine-tuning the authors' released weights on one's own data.
    #[serde(default)]
    pub init: Option<PathBuf>,
    /// Start only the pose network from this checkpoint folder's `pose_net.safetensors` (e.g. a
    /// [`Supervision::PoseOnMesh`] warm-up), the depth network from scratch (or from `init`).
    #[serde(default)]
    pub pose_init: Option<PathBuf>,
    /// The authors' training K: their `random_crop` subtracts a further
    /// [`AUTHORS_TRAINING_K_OFFSET_PX`] (32) from `cx` and `cy` of every *training* sample ("for
    /// undistortion", `datasets.py`), after the crop's own shift; validation and inference do not.
    /// On, training samples get that K (`crate::data::load_sample`), so a network trains as theirs
    /// did; off (the default), the K of the pixels the network sees. docs/authors-code.md.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub authors_training_k_offset: bool,
    /// float32 (the default) or float64 ([`Precision`]). Checkpoints are written in this kind.
    #[serde(default, skip_serializing_if = "is_float32")]
    pub precision: Precision,
}

fn is_float32(p: &Precision) -> bool {
    *p == Precision::Float32
}

/// What [`TrainConfig::authors_training_k_offset`] subtracts from `cx` and `cy`, pixels (the
/// authors' `margin = 32` in their `random_crop`).
pub const AUTHORS_TRAINING_K_OFFSET_PX: f64 = 32.0;

fn is_zero<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

fn one() -> f64 {
    1.0
}

fn default_out() -> PathBuf {
    PathBuf::from("runs/train")
}
fn yes() -> bool {
    true
}
fn default_loader_threads() -> usize {
    2
}
fn default_prefetch() -> usize {
    4
}
fn default_device() -> String {
    "cpu".into()
}

/// Command-line overrides (`structmdc train --config FILE [--variant ..] [--data ..] [--out ..]
/// [--steps N] [--seed N] [--device ..] [--resume]`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainOverrides {
    pub variant: Option<Variant>,
    pub data: Option<PathBuf>,
    pub out: Option<PathBuf>,
    /// Replaces `steps` / `epochs` with this many steps.
    pub steps: Option<u64>,
    pub device: Option<String>,
    /// Continue from `OUT/checkpoints/latest` (an error when there is none).
    pub resume: bool,
    /// Start from these weights (see [`TrainConfig::init`]).
    #[serde(default)]
    pub init: Option<PathBuf>,
    /// Start a fresh run in a folder that holds another run (its checkpoints and logs are removed).
    #[serde(default)]
    pub force: bool,
    /// Replaces the configuration's `seed` (network initialisation, batches, crops, augmentation).
    #[serde(default)]
    pub seed: Option<u64>,
    /// Replaces the configuration's `supervision` (see [`Supervision`]).
    #[serde(default)]
    pub supervision: Option<Supervision>,
}

impl TrainConfig {
    /// How this run makes its network's inputs: its variant, sketch, feature budget and the loss's
    /// outlier filter. A checkpoint's `state.json` keeps the configuration, so
    /// [`InputSpec::for_checkpoint`] gives the same spec back.
    pub fn input_spec(&self) -> InputSpec {
        InputSpec::new(self.variant, self.mesh, self.fill_mode, self.budget, &self.loss)
    }

    /// The training data as this run reads it: `data`'s lists, `validation_sequences` held out,
    /// and training samples' K as [`TrainConfig::authors_training_k_offset`] says.
    pub fn open_data(&self) -> Result<crate::data::PreparedData> {
        let mut data = crate::data::PreparedData::open(&self.data)?;
        data.hold_out(&self.validation_sequences)?;
        data.authors_training_k_offset = self.authors_training_k_offset;
        Ok(data)
    }

    /// Reads and validates a JSON configuration file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        let cfg: TrainConfig = serde_json::from_str(&text).map_err(|e| TrainError::Config(format!("{}: {e}", path.display())))?;
        cfg.validate().map_err(|e| TrainError::Config(format!("{}: {e}", path.display())))?;
        Ok(cfg)
    }

    /// The configuration with the overrides applied (and validated).
    pub fn with_overrides(&self, o: &TrainOverrides) -> Result<Self> {
        let mut c = self.clone();
        if let Some(v) = o.variant {
            c.variant = v;
        }
        if let Some(d) = &o.data {
            c.data = d.clone();
        }
        if let Some(d) = &o.out {
            c.out = d.clone();
        }
        if let Some(s) = o.steps {
            c.steps = Some(s);
            c.epochs = None;
        }
        if let Some(d) = &o.device {
            c.device = d.clone();
        }
        if let Some(i) = &o.init {
            c.init = Some(i.clone());
        }
        if let Some(s) = o.supervision {
            c.supervision = s;
        }
        if let Some(s) = o.seed {
            c.seed = s;
        }
        if let Some(dir) = c.init.clone() {
            let m =
                structmdc_models::read_checkpoint_config(&dir).map_err(|e| TrainError::Config(format!("--init {}: {e}", dir.display())))?;
            if o.variant.is_some() && m.variant != c.variant {
                return Err(TrainError::Config(format!(
                    "--init {} holds a {} network, but --variant {} was asked for",
                    dir.display(),
                    m.variant,
                    c.variant
                )));
            }
            c.variant = m.variant;
            c.model = Some(m);
            if let Some(p) = crate::checkpoint::init_pose_config(&dir)? {
                c.pose_net = Some(p);
            }
        }
        c.validate()?;
        Ok(c)
    }

    /// The depth network's configuration for this run.
    pub fn model_config(&self) -> ModelConfig {
        let mut m = match (&self.model, self.model_size) {
            (Some(m), _) => m.clone(),
            (None, ModelSize::Paper) => ModelConfig::for_variant(self.variant),
            (None, ModelSize::Tiny) => ModelConfig::tiny(self.variant),
        };
        m.variant = self.variant;
        m
    }

    pub fn pose_net_config(&self) -> PoseNetConfig {
        match (&self.pose_net, self.model_size) {
            (Some(p), _) => p.clone(),
            (None, ModelSize::Paper) => PoseNetConfig::default(),
            (None, ModelSize::Tiny) => PoseNetConfig::tiny(),
        }
    }

    /// Total optimiser steps for a training set of `triplets` samples.
    pub fn total_steps(&self, triplets: usize) -> u64 {
        match (self.steps, self.epochs) {
            (Some(s), _) => s,
            (None, Some(e)) => (e * triplets as f64 / self.batch_size as f64).ceil().max(0.0) as u64,
            (None, None) => 0,
        }
    }

    /// The learning rate of step `step` (0-based) with `triplets` training samples.
    pub fn lr_at(&self, step: u64, triplets: usize) -> f64 {
        let position = match self.schedule_unit {
            ScheduleUnit::Steps => step as f64,
            ScheduleUnit::Epochs => step as f64 * self.batch_size as f64 / triplets.max(1) as f64,
        };
        let mut lr = self.lr_schedule.first().map(|p| p[1]).unwrap_or(0.0);
        for p in &self.lr_schedule {
            // A small tolerance so that "epoch 20" starts at the step whose epoch rounds to 20.
            if position + 1e-9 >= p[0] {
                lr = p[1];
            }
        }
        lr
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(TrainError::Config(m));
        self.budget.validate().map_err(TrainError::Config)?;
        match (self.steps, self.epochs) {
            (Some(_), Some(_)) => return bad("give either `steps` or `epochs`, not both".into()),
            (None, None) => return bad("give `steps` or `epochs`".into()),
            (None, Some(e)) if !(e.is_finite() && e > 0.0) => return bad(format!("epochs {e} must be positive")),
            _ => {}
        }
        if self.batch_size == 0 {
            return bad("batch_size must be at least 1".into());
        }
        let min = structmdc_models::MIN_INPUT_SIZE as u32;
        if self.crop[0] < min || self.crop[1] < min {
            return bad(format!("crop {:?} must be at least {min}x{min}", self.crop));
        }
        if self.supervision == Supervision::PoseOnMesh && !self.model_config().variant.uses_mesh_depth() {
            return bad(format!(
                "supervision pose-on-mesh needs a variant with mesh depth (P+L+M or P+L+M+R), not {}",
                self.model_config().variant.name()
            ));
        }
        if !(self.pose_lr_scale.is_finite() && self.pose_lr_scale > 0.0) {
            return bad(format!("pose_lr_scale must be finite and > 0, got {}", self.pose_lr_scale));
        }
        if !(self.mdr_lr_scale.is_finite() && self.mdr_lr_scale > 0.0) {
            return bad(format!("mdr_lr_scale must be finite and > 0, got {}", self.mdr_lr_scale));
        }
        if let Some(d) = self.weight_average_decay {
            if !(d > 0.0 && d < 1.0) {
                return bad(format!("weight_average_decay must lie in (0, 1), got {d}"));
            }
        }
        if self.lr_schedule.is_empty() || self.lr_schedule[0][0] != 0.0 {
            return bad("lr_schedule must start with a [0, lr] entry".into());
        }
        for w in self.lr_schedule.windows(2) {
            // NaN boundaries fail too.
            if w[1][0].partial_cmp(&w[0][0]) != Some(std::cmp::Ordering::Greater) {
                return bad(format!("lr_schedule boundaries must increase: {:?}", self.lr_schedule));
            }
        }
        if self.lr_schedule.iter().any(|p| !(p[1].is_finite() && p[1] >= 0.0)) {
            return bad(format!("learning rates must be finite and >= 0: {:?}", self.lr_schedule));
        }
        let a = &self.adam;
        if !(0.0..1.0).contains(&a.beta1) || !(0.0..1.0).contains(&a.beta2) || a.eps.is_nan() || a.eps <= 0.0 {
            return bad(format!("adam needs 0 <= beta < 1 and eps > 0, got {a:?}"));
        }
        let g = &self.augment;
        let [lo, hi] = g.feature_removal_fraction;
        let fractions_ordered = 0.0 <= lo && lo <= hi && hi <= 1.0; // false for NaN
        if !((0.0..=1.0).contains(&g.feature_removal_probability) && fractions_ordered) {
            return bad(format!("augment: probability and fractions must lie in [0, 1] (low <= high), got {g:?}"));
        }
        if self.loader_threads == 0 || self.prefetch_batches == 0 {
            return bad("loader_threads and prefetch_batches must be at least 1".into());
        }
        if self.threads == Some(0) {
            return bad("threads must be at least 1".into());
        }
        self.model_config().validate().map_err(|e| TrainError::Config(e.to_string()))?;
        self.pose_net_config().validate().map_err(|e| TrainError::Config(e.to_string()))?;
        Ok(())
    }
}
