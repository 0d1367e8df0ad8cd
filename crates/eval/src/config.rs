//! What to evaluate: [`EvalConfig`] and its small option types.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use structmdc_features::FeatureBudget;
use structmdc_mesh::MeshConfig;
use structmdc_raster::FillMode;

use crate::error::EvalError;

/// Which frames of the prepared layout are evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EvalSplit {
    /// `test_frames.txt`.
    #[default]
    Test,
    /// The middle frames `t` of `train_triplets.txt` (each once, in list order).
    Train,
}

impl FromStr for EvalSplit {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "test" => Ok(EvalSplit::Test),
            "train" => Ok(EvalSplit::Train),
            other => Err(EvalError::Config(format!("unknown split {other:?}: expected test or train"))),
        }
    }
}

impl fmt::Display for EvalSplit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            EvalSplit::Test => "test",
            EvalSplit::Train => "train",
        })
    }
}

/// Which checkpoint of a training run folder (given to [`EvalConfig::checkpoints`]) is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunCheckpoint {
    /// `checkpoints/latest`, the end of training.
    #[default]
    Latest,
    /// The saved step with the lowest validation MAE in the run's `val_log.jsonl`
    /// (`structmdc_train::best_validation_checkpoint`): chosen on the validation sequences, never on
    /// the split being scored.
    BestValidation,
    /// The authors' rule (`structmdc_train::best_mae_rmse_checkpoint`): the last validated step,
    /// from the run's `validation_start_step`, whose MAE and RMSE rounded to 0.001 mm are both at
    /// most the best so far's. Their released "best" weights were chosen so on the test list.
    BestMaeRmse,
}

/// Frames to draw figures for: one frame `"<seq>/<ts>"`, or a count of frames evenly spaced over
/// the evaluated list. On the command line a plain integer is a count, anything else a frame.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum FigureSelect {
    Count(usize),
    Frame(String),
}

impl FromStr for FigureSelect {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        if let Ok(n) = s.parse::<usize>() {
            return Ok(FigureSelect::Count(n));
        }
        match s.split_once('/') {
            Some((a, b)) if !a.is_empty() && !b.is_empty() && !b.contains('/') => Ok(FigureSelect::Frame(s.to_string())),
            _ => Err(EvalError::Config(format!("figure frame {s:?} is neither a count nor <sequence>/<timestamp>"))),
        }
    }
}

/// Table output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TableFormat {
    #[default]
    Md,
    Latex,
}

impl FromStr for TableFormat {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "md" | "markdown" => Ok(TableFormat::Md),
            "latex" | "tex" => Ok(TableFormat::Latex),
            other => Err(EvalError::Config(format!("unknown table format {other:?}: expected md or latex"))),
        }
    }
}

/// Point-cloud file encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlyFormat {
    Ascii,
    /// `binary_little_endian 1.0`: 3 x f32 + 3 x u8 a vertex (about 4.6 MB at 640x480).
    #[default]
    BinaryLittleEndian,
}

/// An evaluation run (`structmdc eval`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// The prepared layout (`docs/prepared-layout.md`).
    pub data: PathBuf,
    pub split: EvalSplit,
    /// Model checkpoints: a checkpoint folder (`model.safetensors` + `config.json`), a
    /// `.safetensors` file with `config.json` beside it, or a training run folder (the
    /// checkpoint [`Self::run_checkpoint`] picks is used). The variant comes from each `config.json`.
    pub checkpoints: Vec<PathBuf>,
    /// Which checkpoint of a training run folder is scored.
    pub run_checkpoint: RunCheckpoint,
    /// Also score the classical rows (points-only Delaunay, CDT in `plane` and `image-linear`
    /// mode), which need no network.
    pub classical: bool,
    /// Evaluate at most this many frames, evenly spaced over the split; `None`: all.
    pub limit: Option<usize>,
    /// "cpu", "cuda" or "cuda:N".
    pub device: String,
    /// Where per-frame JSON, the summary, tables and figures go; `None`: nothing is written.
    pub out: Option<PathBuf>,
    /// Frames to draw figures and point clouds for (needs `out`).
    pub figures: Vec<FigureSelect>,
    /// Ground truth must lie strictly inside `(min_depth, max_depth)` metres.
    pub min_depth: f64,
    pub max_depth: f64,
    /// Structural-sketch settings for the classical rows, and for the model input of checkpoints
    /// whose training `state.json` does not say (a training checkpoint's own settings win).
    pub mesh: MeshConfig,
    pub fill_mode: FillMode,
    /// Encoding of the point clouds.
    pub ply_format: PlyFormat,
    /// libtorch intra-op threads (`None`: libtorch's default).
    pub threads: Option<usize>,
    /// Evaluate a centre crop: networks run on the image without this many pixels on every side
    /// (K shifted accordingly) and only those pixels are scored, as the authors evaluate VOID and
    /// NYUv2 (16 px: 608x448 of 640x480). 0: the whole frame.
    pub crop_margin: u32,
    /// The features the classical mesh rows are built from (those P+L+M gets: the paper's 150).
    pub budget: FeatureBudget,
    /// Draw the progress bar (hidden anyway when stderr is not a terminal).
    pub progress: bool,
    /// Only the split's frames of these sequences (empty: all). With the train split and a run's
    /// `validation_sequences`, the frames its validation scored: choose on them, not on the test split.
    pub sequences: Vec<String>,
    /// Also score each checkpoint with the CDT residual correction
    /// (`structmdc_raster::correct_by_vertex_residual` over the frame's CDT mesh of `budget` and
    /// `mesh`), a row of its own after the plain model rows. Not in the paper.
    pub cdt_residual: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            data: PathBuf::new(),
            split: EvalSplit::Test,
            checkpoints: Vec::new(),
            run_checkpoint: RunCheckpoint::Latest,
            classical: true,
            limit: None,
            device: "cpu".into(),
            out: None,
            figures: Vec::new(),
            min_depth: 0.2,
            max_depth: 5.0,
            mesh: MeshConfig::default(),
            fill_mode: FillMode::Plane,
            ply_format: PlyFormat::BinaryLittleEndian,
            threads: None,
            crop_margin: 0,
            budget: FeatureBudget::paper(),
            progress: true,
            sequences: Vec::new(),
            cdt_residual: false,
        }
    }
}

impl EvalConfig {
    pub fn validate(&self) -> Result<(), EvalError> {
        if self.checkpoints.is_empty() && !self.classical {
            return Err(EvalError::Config("nothing to evaluate: no checkpoints and classical rows off".into()));
        }
        if !(self.min_depth.is_finite() && self.max_depth.is_finite() && 0.0 <= self.min_depth && self.min_depth < self.max_depth) {
            return Err(EvalError::Config(format!(
                "need finite 0 <= min_depth < max_depth, got {} and {}",
                self.min_depth, self.max_depth
            )));
        }
        if self.limit == Some(0) {
            return Err(EvalError::Config("limit must be at least 1".into()));
        }
        if !self.figures.is_empty() && self.out.is_none() {
            return Err(EvalError::Config("figures need an output folder (out)".into()));
        }
        if self.threads == Some(0) {
            return Err(EvalError::Config("threads must be at least 1".into()));
        }
        if self.cdt_residual && self.crop_margin > 0 {
            // The network predicts only the centre: the vertices in the margin have no prediction
            // to correct.
            return Err(EvalError::Config("the CDT residual correction needs crop margin 0".into()));
        }
        Ok(())
    }
}
