//! [`InputSpec`]: how a network's inputs are made from a frame's features, and where a checkpoint
//! says so.

use std::path::Path;

use serde::Deserialize;
use structmdc_features::{apply_budget, FeatureBudget, FrameFeatures};
use structmdc_losses::LossConfig;
use structmdc_mesh::MeshConfig;
use structmdc_models::Variant;
use structmdc_raster::FillMode;

use crate::error::{InferError, Result};

/// A training checkpoint's state file: it records the configuration the network was trained with.
pub const TRAINING_STATE_FILE: &str = "state.json";

/// The parts of a training checkpoint's `state.json` that say how its inputs were made (the
/// training configuration's field names; everything else in the file is the trainer's).
#[derive(Deserialize)]
struct TrainingState {
    step: u64,
    config: TrainingInputs,
}

#[derive(Deserialize)]
struct TrainingInputs {
    #[serde(default)]
    mesh: MeshConfig,
    #[serde(default)]
    fill_mode: FillMode,
    #[serde(default)]
    budget: FeatureBudget,
    #[serde(default)]
    loss: LossConfig,
}

/// How the network input and the sparse-loss target are made from a frame's features.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputSpec {
    pub variant: Variant,
    pub mesh: MeshConfig,
    pub fill_mode: FillMode,
    /// Which of the frame's ranked features the variant gets (P: points only; else points and lines).
    pub budget: FeatureBudget,
    /// The outlier filter whose validity the sparse-to-dense pool takes (KBNet's kernel and
    /// threshold, 7 px and 1.5 m), as KBNet's training and inference do; `None`: the raw validity.
    pub validity_filter: Option<(i64, f64)>,
}

impl InputSpec {
    /// The spec of a training configuration's parts: the sketch settings, the feature budget and
    /// the loss's outlier filter (which the pool variants' validity goes through).
    pub fn new(variant: Variant, mesh: MeshConfig, fill_mode: FillMode, budget: FeatureBudget, loss: &LossConfig) -> Self {
        InputSpec { variant, mesh, fill_mode, budget, validity_filter: Some((loss.outlier_kernel_size, loss.outlier_threshold_m)) }
    }

    /// The defaults for a variant (the paper's budget, KBNet's outlier filter, default sketch).
    pub fn for_variant(variant: Variant) -> Self {
        InputSpec {
            variant,
            mesh: MeshConfig::default(),
            fill_mode: FillMode::default(),
            budget: FeatureBudget::paper(),
            validity_filter: Some((7, 1.5)),
        }
    }

    /// How a checkpoint's network takes its inputs: a training checkpoint's `state.json` records the
    /// settings it was trained with (sketch, budget, outlier filter); any other checkpoint (an
    /// import) gets the defaults of its variant. The one place evaluation and `complete` get this.
    pub fn for_checkpoint(dir: &Path, variant: Variant) -> Result<(Self, Option<u64>)> {
        let path = dir.join(TRAINING_STATE_FILE);
        if !path.is_file() {
            return Ok((InputSpec::for_variant(variant), None));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| InferError::io(&path, e))?;
        let state: TrainingState = serde_json::from_str(&text).map_err(|e| InferError::checkpoint(&path, e))?;
        let c = state.config;
        let spec = InputSpec::new(variant, c.mesh, c.fill_mode, c.budget, &c.loss);
        Ok((spec, Some(state.step)))
    }

    /// The frame's features this variant gets: its budget of the ranked points (and lines).
    pub fn budgeted(&self, ff: &FrameFeatures) -> FrameFeatures {
        apply_budget(ff, &self.budget, self.variant.uses_lines())
    }
}
