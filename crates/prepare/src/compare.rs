//! What the structural sketch buys: the prepared (CDT, line-constrained) mesh depth against the
//! points-only Delaunay scaffold (VOICED-style: the same feature set's points, lines ignored),
//! both scored against ground truth with `structmdc-metrics`. The feature set is the one the mesh
//! depth PNG was made from: the budgeted P+L+M input of the stored pool, under the budget that
//! `manifest.json` records.

use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use structmdc_features::{
    apply_budget, depth_to_png_value, layout, png_value_to_depth, read_depth_png_sized, read_features_json, DepthMap, FeatureBudget,
    FileKind, PreparedFrame,
};
use structmdc_mesh::{build_point_delaunay, MeshConfig};
use structmdc_metrics::{evaluate_image, ImageMetrics, MetricsAccumulator, MetricsConfig};
use structmdc_raster::{rasterize, FillMode};

use crate::common::list_dir;
use crate::error::{PrepareError, Result};

/// MAE of mesh depth and of the points-only scaffold against ground truth, averaged over frames
/// (each frame's MAE first, as the evaluation protocol does), in millimetres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SketchComparison {
    /// Frames with at least one common pixel.
    pub frames: usize,
    /// Pixels with ground truth in the evaluation range inside both hulls, summed over frames.
    pub pixels: usize,
    /// On the common pixels: the like-for-like comparison.
    pub mesh_mae_mm: f64,
    pub scaffold_mae_mm: f64,
    /// Each inside its own hull.
    pub mesh_own_hull_mae_mm: f64,
    pub scaffold_own_hull_mae_mm: f64,
    /// Fraction of in-range ground-truth pixels inside each hull.
    pub mesh_coverage: f64,
    pub scaffold_coverage: f64,
}

/// Every prepared frame under `out`: each `<seq>/features/<ts>.json`.
fn features_files(out: &Path) -> Result<Vec<PreparedFrame>> {
    let kind = FileKind::Features;
    let mut v = Vec::new();
    for seq in list_dir(out)?.into_iter().filter(|p| p.is_dir()) {
        let Some(sequence) = seq.file_name().and_then(|s| s.to_str()) else { continue };
        let Ok(files) = list_dir(&seq.join(kind.dir_name())) else { continue };
        for f in files {
            if f.extension().and_then(|e| e.to_str()) == Some(kind.extension()) {
                if let Some(ts) = f.file_stem().and_then(|s| s.to_str()) {
                    v.push(PreparedFrame::new(sequence, ts));
                }
            }
        }
    }
    v.sort();
    Ok(v)
}

struct FrameScore {
    common: ImageMetrics,
    scaffold_common: ImageMetrics,
    mesh_own: ImageMetrics,
    scaffold_own: ImageMetrics,
    in_range: usize,
}

/// The budget the prepared folder's manifest records (the paper's when it has none).
pub(crate) fn manifest_budget(out: &Path) -> FeatureBudget {
    std::fs::read(out.join(layout::MANIFEST_FILE))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|m| serde_json::from_value(m.get("budget")?.clone()).ok())
        .unwrap_or_else(FeatureBudget::paper)
}

fn score(
    out: &Path,
    frame: &PreparedFrame,
    budget: &FeatureBudget,
    mesh_cfg: &MeshConfig,
    mode: FillMode,
    protocol: &MetricsConfig,
) -> Result<FrameScore> {
    let pool = read_features_json(frame.path(out, FileKind::Features))?;
    let ff = apply_budget(&pool, budget, true);
    let (w, h) = (ff.width, ff.height);
    let gt = read_depth_png_sized(frame.path(out, FileKind::GroundTruth), w, h)?;
    let mesh = read_depth_png_sized(frame.path(out, FileKind::MeshDepth), w, h)?;
    let scaffold_mesh =
        build_point_delaunay(&ff, mesh_cfg).map_err(|e| PrepareError::Config(format!("{}: {e}", out.join(&frame.sequence).display())))?;
    let mut scaffold = rasterize(&scaffold_mesh, w, h, mode).depth;
    // Same 1/256 m quantisation as the prepared mesh depth PNG, so neither side gains from it.
    for z in &mut scaffold.data {
        *z = png_value_to_depth(depth_to_png_value(*z));
    }
    let inside_mesh: Vec<bool> = mesh.data.iter().map(|&z| z > 0.0).collect();
    let inside_scaffold: Vec<bool> = scaffold.data.iter().map(|&z| z > 0.0).collect();
    let both: Vec<bool> = inside_mesh.iter().zip(&inside_scaffold).map(|(&a, &b)| a && b).collect();
    let eval = |pred: &DepthMap, mask: &[bool]| {
        evaluate_image(&pred.data, &gt.data, Some(mask), protocol).map_err(|e| PrepareError::Config(e.to_string()))
    };
    let (lo, hi) = (protocol.min_depth_m as f32, protocol.max_depth_m as f32);
    Ok(FrameScore {
        common: eval(&mesh, &both)?,
        scaffold_common: eval(&scaffold, &both)?,
        mesh_own: eval(&mesh, &inside_mesh)?,
        scaffold_own: eval(&scaffold, &inside_scaffold)?,
        in_range: gt.data.iter().filter(|&&z| z > lo && z < hi).count(),
    })
}

/// Scores every prepared frame under `out` (each `<seq>/features/<ts>.json` with its ground
/// truth and mesh depth): the prepared mesh depth against the points-only Delaunay scaffold of
/// the same features (the budgeted P+L+M input of the pool, budget from `out/manifest.json`) (built with `mesh_cfg`, filled with `mode`, quantised like the PNG), over
/// ground truth in the evaluation protocol's range (`MetricsConfig::default()`: 0.2-5 m).
pub fn compare_sketch_to_scaffold(out: &Path, mesh_cfg: &MeshConfig, mode: FillMode) -> Result<SketchComparison> {
    let protocol = MetricsConfig::default();
    let budget = manifest_budget(out);
    let frames = features_files(out)?;
    let scores: Vec<FrameScore> =
        frames.par_iter().map(|frame| score(out, frame, &budget, mesh_cfg, mode, &protocol)).collect::<Result<Vec<_>>>()?;
    let mean = |f: &dyn Fn(&FrameScore) -> &ImageMetrics| {
        let mut acc = MetricsAccumulator::new();
        scores.iter().for_each(|s| acc.add(f(s)));
        let agg = acc.finish();
        (agg.mean.map_or(f64::NAN, |m| m.mae_mm), agg.total_valid_pixels as usize, agg.images_evaluated() as usize)
    };
    let (mesh_mae_mm, pixels, used) = mean(&|s| &s.common);
    let (scaffold_mae_mm, _, _) = mean(&|s| &s.scaffold_common);
    let (mesh_own_hull_mae_mm, mesh_px, _) = mean(&|s| &s.mesh_own);
    let (scaffold_own_hull_mae_mm, scaffold_px, _) = mean(&|s| &s.scaffold_own);
    let in_range = scores.iter().map(|s| s.in_range).sum::<usize>().max(1) as f64;
    Ok(SketchComparison {
        frames: used,
        pixels,
        mesh_mae_mm,
        scaffold_mae_mm,
        mesh_own_hull_mae_mm,
        scaffold_own_hull_mae_mm,
        mesh_coverage: mesh_px as f64 / in_range,
        scaffold_coverage: scaffold_px as f64 / in_range,
    })
}
