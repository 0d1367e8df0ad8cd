//! The feature budget: at most `max_features` points and lines together per frame (150, as in the
//! paper's VOID and NYUv2 runs).
//!
//! Selection policy (deterministic; ties broken by detection order, which is itself
//! deterministic):
//! 1. lines, longest first, up to `floor(max_features * line_share)`: the paper's front end
//!    favours lines, which carry the structure (object boundaries) the mesh depth is built on,
//!    and a long line constrains far more of the mesh than a point;
//! 2. points, strongest Shi-Tomasi response first, skipping any point within
//!    `point_line_min_distance_px` of a kept line (the line already pins that spot down; a point
//!    next to it only makes sliver triangles), until the budget is full;
//! 3. if points run out first, more lines (longest first) fill the rest of the budget.

use serde::{Deserialize, Serialize};

use crate::sampling::{SampledLine, SampledPoint, SamplingStats};
use crate::{DetectError, Result, Segment};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BudgetParams {
    /// Most features (points + lines) per frame.
    pub max_features: usize,
    /// Share of the budget lines get first, in [0, 1].
    pub line_share: f64,
    /// Points closer than this to a kept line are dropped, pixels (0 = keep them).
    pub point_line_min_distance_px: f64,
}

impl Default for BudgetParams {
    fn default() -> Self {
        Self { max_features: 150, line_share: 0.5, point_line_min_distance_px: 2.0 }
    }
}

impl BudgetParams {
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.line_share) {
            return Err(DetectError::Config(format!("budget.line_share must be in [0, 1], got {}", self.line_share)));
        }
        if !(self.point_line_min_distance_px >= 0.0 && self.point_line_min_distance_px.is_finite()) {
            return Err(DetectError::Config(format!(
                "budget.point_line_min_distance_px must be finite and >= 0, got {}",
                self.point_line_min_distance_px
            )));
        }
        Ok(())
    }
}

/// Applies the budget (see the module docs). Counts what it drops in `stats`; returns points in
/// response order and lines in length order.
pub fn select(
    points: Vec<SampledPoint>,
    lines: Vec<SampledLine>,
    b: &BudgetParams,
    stats: &mut SamplingStats,
) -> (Vec<SampledPoint>, Vec<SampledLine>) {
    let mut lines: Vec<(usize, SampledLine)> = lines.into_iter().enumerate().collect();
    lines.sort_by(|a, c| c.1.length.total_cmp(&a.1.length).then(a.0.cmp(&c.0)));
    let mut points: Vec<(usize, SampledPoint)> = points.into_iter().enumerate().collect();
    points.sort_by(|a, c| c.1.response.total_cmp(&a.1.response).then(a.0.cmp(&c.0)));

    let line_cap = ((b.max_features as f64 * b.line_share).floor() as usize).min(b.max_features);
    let n_first = line_cap.min(lines.len());
    let kept_lines: Vec<SampledLine> = lines[..n_first].iter().map(|l| l.1).collect();
    let segs: Vec<Segment> = kept_lines.iter().map(|l| Segment::from(&l.feature)).collect();

    let mut kept_points = Vec::new();
    for (_, p) in points {
        let near = b.point_line_min_distance_px > 0.0
            && segs.iter().any(|s| s.distance_to(p.feature.x, p.feature.y) < b.point_line_min_distance_px);
        if near {
            stats.points_rejected_near_line += 1;
        } else if kept_lines.len() + kept_points.len() < b.max_features {
            kept_points.push(p);
        } else {
            stats.points_over_budget += 1;
        }
    }
    let room = b.max_features - kept_lines.len() - kept_points.len();
    let n_more = room.min(lines.len() - n_first);
    let mut out_lines = kept_lines;
    out_lines.extend(lines[n_first..n_first + n_more].iter().map(|l| l.1));
    stats.lines_over_budget += lines.len() - out_lines.len();
    stats.lines_endpoints_shrunk += out_lines.iter().filter(|l| l.shrunk).count();
    (kept_points, out_lines)
}
