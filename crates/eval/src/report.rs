//! What an evaluation run returns (and writes as `summary.json`).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use structmdc_metrics::{AggregateMetrics, DepthErrors, MetricsConfig, RegionSplit};
use structmdc_models::Variant;
use structmdc_raster::FillMode;

use crate::config::EvalSplit;

/// The triangulation behind a classical row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scaffold {
    /// Plain Delaunay of the point features, lines ignored (the points-only scaffold).
    PointDelaunay,
    /// The structural sketch: CDT of points and line endpoints, lines as constraints.
    Cdt,
}

/// Which pixels a classical row is scored on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Coverage {
    /// Only the pixels the mesh covers (its mask).
    Covered,
    /// All pixels, with depth 0 outside the mesh (an error there).
    All,
    /// All pixels, the mesh inside its hull and the nearest covered pixel's depth outside it
    /// (`structmdc_raster::fill_nearest`): the fair classical dense row networks are judged against.
    Filled,
}

/// What a row is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MethodKind {
    /// A trained network of one ablation variant.
    Model {
        variant: Variant,
        /// The checkpoint folder or weights file as resolved (a run folder's latest checkpoint).
        checkpoint: PathBuf,
        /// The training step, when the checkpoint has a training `state.json`.
        step: Option<u64>,
        /// The sketch settings its input was computed with.
        fill_mode: FillMode,
        /// Its prediction corrected by the residual at the CDT's vertices
        /// ([`crate::EvalConfig::cdt_residual`]).
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        cdt_residual: bool,
    },
    /// Mesh depth alone, no network.
    Classical { scaffold: Scaffold, fill_mode: FillMode, coverage: Coverage },
}

/// One frame's score for one method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameResult {
    /// `<seq>/<ts>`.
    pub frame: String,
    /// Pixels with ground truth in range (and, for covered rows, under the mesh).
    pub valid_pixels: u64,
    /// `None` when `valid_pixels == 0`.
    pub errors: Option<DepthErrors>,
    /// Model forward, or mesh + raster, in milliseconds.
    pub ms: f64,
    /// Percent of the in-range ground-truth pixels the mesh covers (classical rows).
    pub covered_percent: Option<f64>,
    /// The scored pixels inside the hull of the frame's mesh and outside it (see [`HullSplit`]).
    pub hull: RegionSplit,
}

/// Where a row's error is: its scored pixels split by the hull of each frame's mesh, the pixels
/// the mesh depth of the frame's CDT sketch covers (the evaluation's budget, mesh settings and fill
/// mode: the classical CDT rows' covered pixels), the same pixels for every row of a frame. Tells
/// "worse where the mesh is right" (inside) from "does not extrapolate" (outside).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HullSplit {
    /// Image-weighted means over the frames with valid pixels inside the hull.
    pub inside: AggregateMetrics,
    /// ... outside the hull.
    pub outside: AggregateMetrics,
    /// Mean over the frames with valid pixels of the percent of them inside the hull.
    pub mean_inside_percent: Option<f64>,
}

/// One row of the tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodReport {
    /// Row label, e.g. `P+L+M+R (Struct-MDC) [plmr/step-3000]` or `CDT, plane [covered pixels]`.
    pub name: String,
    /// File-name form of `name` (`per_frame/<slug>.jsonl`).
    pub slug: String,
    #[serde(flatten)]
    pub kind: MethodKind,
    /// Image-weighted means over the frames.
    pub metrics: AggregateMetrics,
    /// Mean time per frame, ms: model forward (after one untimed warm-up forward), or mesh +
    /// raster for the classical rows (shared by a scaffold's two rows).
    pub ms_per_frame: f64,
    /// Mean of the per-frame covered percentages (classical rows).
    pub mean_covered_percent: Option<f64>,
    /// The metrics inside and outside the mesh's hull.
    pub hull: HullSplit,
    /// Per-frame results, in frame order (written to `per_frame/<slug>.jsonl`, not to the summary).
    #[serde(skip)]
    pub per_frame: Vec<FrameResult>,
}

impl MethodReport {
    pub fn variant(&self) -> Option<Variant> {
        match self.kind {
            MethodKind::Model { variant, .. } => Some(variant),
            MethodKind::Classical { .. } => None,
        }
    }
    /// Scored on all pixels (models and the `All` classical rows), so comparable with each other.
    pub fn on_all_pixels(&self) -> bool {
        !matches!(self.kind, MethodKind::Classical { coverage: Coverage::Covered, .. })
    }
}

/// A point cloud written for a figure frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointCloudFile {
    pub method: String,
    pub path: PathBuf,
    /// Vertices written: the pixels with a finite positive prediction.
    pub vertices: usize,
}

/// The figure of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FigureReport {
    pub frame: String,
    /// The grid PNG.
    pub grid: PathBuf,
    /// Tile titles in reading order (row by row).
    pub tiles: Vec<String>,
    /// The one depth scale of every depth tile, metres (low, high).
    pub depth_range: [f32; 2],
    /// The scale of the error tile, metres (0, high).
    pub error_range: [f32; 2],
    /// The model whose error is shown (lowest mean MAE), if any model was evaluated.
    pub best_method: Option<String>,
    pub point_clouds: Vec<PointCloudFile>,
}

/// Everything [`crate::run_eval`] measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub data: PathBuf,
    pub split: EvalSplit,
    /// Frames evaluated, `<seq>/<ts>`, in order.
    pub frames: Vec<String>,
    /// Image size of the first frame (frames are evaluated at their full prepared size).
    pub image_size: [u32; 2],
    pub device: String,
    pub metrics: MetricsConfig,
    pub methods: Vec<MethodReport>,
    pub figures: Vec<FigureReport>,
    /// Files written under `out` (summary, per-frame JSON, tables, figures).
    pub files: Vec<PathBuf>,
    /// Wall time of the whole run, seconds.
    pub seconds: f64,
}

impl EvalReport {
    pub fn method(&self, name: &str) -> Option<&MethodReport> {
        self.methods.iter().find(|m| m.name == name)
    }
}
