//! The stored feature pool: which of a frame's detected features dataset preparation keeps, so
//! that every variant's budget can be applied later, at load time.
//!
//! The budget itself, the rule that decides what a network sees, is
//! [`structmdc_features::FeatureBudget`] with [`structmdc_features::select_features`]: the P
//! variant (KBNet) gets the first `max_features` points, P+L and the mesh variants at most
//! `max_features` features in total (lines first, up to `line_share` of it). That rule lives in
//! `structmdc-features` alone; this module only ranks and pools:
//!
//! 1. **rank**: points by Shi-Tomasi response, strongest first; lines by image length, longest
//!    first; ties by detection order (itself deterministic);
//! 2. **pool**: keep the union of what the budget gives each kind of variant, in rank order:
//!    - the points-only selection (`select_features(points, [], budget, false)`: the first
//!      `max_features` points, P's input),
//!    - the lines-only selection (`select_features([], lines, budget, true)`: the first
//!      `max_features` lines),
//!    - the points-and-lines selection (`select_features(points, lines, budget, true)`: P+L's
//!      input, which may reach a point ranked below `max_features` when points beside kept lines
//!      are skipped).
//!
//! So a loader that applies the same budget to the stored pool
//! (`structmdc_features::apply_budget(ff, &budget, with_lines)`) gets exactly what it would get
//! from every detected feature. With [`FeatureBudget::unconstrained`] the pool is everything.

pub use structmdc_features::FeatureBudget;
use structmdc_features::{select_features, LineFeature, PointFeature};

use crate::sampling::{SampledLine, SampledPoint, SamplingStats};
use crate::{DetectError, Result};

/// The budget [`crate::DetectConfig`] pools for: the shared [`FeatureBudget`] (the name is kept
/// for older code).
pub type BudgetParams = FeatureBudget;

/// Checks a budget's ranges as a [`DetectError::Config`].
pub fn validate(b: &FeatureBudget) -> Result<()> {
    b.validate().map_err(DetectError::Config)
}

/// Ranks the sampled features and keeps the pool (see the module docs). Counts in `stats` what
/// leaves the pool (`points_over_budget`, `lines_over_budget`) and, for information, how many
/// points the points-and-lines selection skips beside a kept line (`points_rejected_near_line`:
/// not a drop from the pool; those among the first `max_features` are stored, P gets them).
/// Returns points strongest first and lines longest first.
pub fn select(
    points: Vec<SampledPoint>,
    lines: Vec<SampledLine>,
    b: &FeatureBudget,
    stats: &mut SamplingStats,
) -> (Vec<SampledPoint>, Vec<SampledLine>) {
    let mut lines: Vec<(usize, SampledLine)> = lines.into_iter().enumerate().collect();
    lines.sort_by(|a, c| c.1.length.total_cmp(&a.1.length).then(a.0.cmp(&c.0)));
    let mut points: Vec<(usize, SampledPoint)> = points.into_iter().enumerate().collect();
    points.sort_by(|a, c| c.1.response.total_cmp(&a.1.response).then(a.0.cmp(&c.0)));

    let pf: Vec<PointFeature> = points.iter().map(|p| p.1.feature).collect();
    let lf: Vec<LineFeature> = lines.iter().map(|l| l.1.feature).collect();
    let p_only = select_features(&pf, &[], b, false);
    let l_only = select_features(&[], &lf, b, true);
    let both = select_features(&pf, &lf, b, true);

    let mut keep_p = vec![false; pf.len()];
    p_only.points.iter().chain(&both.points).for_each(|&i| keep_p[i] = true);
    let mut keep_l = vec![false; lf.len()];
    l_only.lines.iter().chain(&both.lines).for_each(|&i| keep_l[i] = true);

    let out_points: Vec<SampledPoint> = points.iter().zip(&keep_p).filter(|(_, &k)| k).map(|(p, _)| p.1).collect();
    let out_lines: Vec<SampledLine> = lines.iter().zip(&keep_l).filter(|(_, &k)| k).map(|(l, _)| l.1).collect();
    stats.points_over_budget += pf.len() - out_points.len();
    stats.points_rejected_near_line += both.points_near_line;
    stats.lines_over_budget += lf.len() - out_lines.len();
    stats.lines_endpoints_shrunk += out_lines.iter().filter(|l| l.shrunk).count();
    (out_points, out_lines)
}
