//! LSD line segments: the pure-Rust `lsdetect` crate (Grompone von Gioi et al.'s a-contrario LSD),
//! run at one or more scales, then collinear fragments merged and short segments dropped.
//!
//! Why the extra steps: `lsdetect` is precise but splits long edges into fragments where noise,
//! a corner or a texture interrupts the level-line orientation, and a fragment shorter than the
//! minimum length is lost. Merging fragments that are nearly parallel, nearly on one line and
//! separated by a small gap (or overlapping, which also removes the duplicates of a multi-scale
//! run) recovers those edges as single segments. The `line_recall` example measures what each
//! step adds on synthetic scenes with exact ground truth: on 640x480 frames of small, low-contrast
//! polygons with noise, LSD at scale 0.8 alone recalls 72-83% of the GT line pixels; adding a
//! second run at scale 0.5 and merging gives 90-93%, at precision 1.0 (2 px tolerance).

use serde::{Deserialize, Serialize};

use crate::{DetectError, Result, Segment};

/// When two segments count as fragments of one line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MergeParams {
    /// Largest angle between the two directions, degrees.
    pub max_angle_deg: f64,
    /// Largest distance of either segment's endpoints from the other's supporting line, pixels.
    pub max_offset_px: f64,
    /// Largest gap between them along the line, pixels (overlaps always qualify).
    pub max_gap_px: f64,
}

impl Default for MergeParams {
    fn default() -> Self {
        Self { max_angle_deg: 3.0, max_offset_px: 1.5, max_gap_px: 6.0 }
    }
}

/// Line detector parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LineParams {
    /// LSD working scales in (0, 1] (1 = full resolution; LSD's default is 0.8). With several,
    /// the union of their segments is merged. Default `[0.8, 0.5]`: the coarse scale recovers
    /// low-contrast and noisy edges LSD at 0.8 fragments or misses (recall 0.73 -> 0.90 on small
    /// low-contrast polygons with noise sigma 8, precision 1.0 both; see the `line_recall`
    /// example), at about twice the time.
    pub scales: Vec<f64>,
    /// Merge collinear fragments (`None` = keep LSD's output as is).
    pub merge: Option<MergeParams>,
    /// Segments shorter than this (after merging) are dropped, pixels.
    pub min_length_px: f64,
    /// Most segments returned, longest first (0 = no limit).
    pub max_segments: usize,
}

impl Default for LineParams {
    fn default() -> Self {
        Self { scales: vec![0.8, 0.5], merge: Some(MergeParams::default()), min_length_px: 20.0, max_segments: 0 }
    }
}

impl LineParams {
    pub fn validate(&self) -> Result<()> {
        if self.scales.is_empty() {
            return Err(DetectError::Config("lines.scales must not be empty".into()));
        }
        if let Some(s) = self.scales.iter().find(|s| !(**s > 0.0 && **s <= 1.0)) {
            return Err(DetectError::Config(format!("lines.scales must be in (0, 1], got {s}")));
        }
        if !(self.min_length_px >= 0.0 && self.min_length_px.is_finite()) {
            return Err(DetectError::Config(format!("lines.min_length_px must be finite and >= 0, got {}", self.min_length_px)));
        }
        if let Some(m) = &self.merge {
            let ok = |v: f64| v >= 0.0 && v.is_finite();
            if !(ok(m.max_angle_deg) && m.max_angle_deg < 90.0 && ok(m.max_offset_px) && ok(m.max_gap_px)) {
                return Err(DetectError::Config(format!("lines.merge has a negative, non-finite or >= 90 degree tolerance: {m:?}")));
            }
        }
        Ok(())
    }
}

/// Runs LSD at one scale; coordinates in input pixels (pixel centres at integers).
pub fn lsd(gray: &[f32], w: usize, h: usize, scale: f64) -> Result<Vec<Segment>> {
    // lsdetect 0.4.0 panics (slice index out of range in its anti-alias blur) when the image is
    // not wider and taller than the blur radius, ceil(0.6 / scale * sqrt(2 ln 1000)); found by
    // the property test. An image that small has no line worth having at that scale.
    if scale < 1.0 {
        let radius = (0.6 / scale * (2.0 * 1000f64.ln()).sqrt()).ceil() as usize;
        if w <= radius + 1 || h <= radius + 1 {
            return Ok(Vec::new());
        }
    }
    // lsdetect reads f32 samples as gray levels directly; a NaN would only spoil its gradients.
    let clean: Vec<f32> = gray.iter().map(|&v| if v.is_finite() { v } else { 0.0 }).collect();
    let found = lsdetect::detect(&clean, w, h, scale).map_err(|e| DetectError::Lsd(e.to_string()))?;
    Ok(found
        .into_iter()
        .map(|s| Segment { x_s: s.x1, y_s: s.y1, x_e: s.x2, y_e: s.y2, width: s.width, log_nfa: s.log_nfa })
        .filter(Segment::is_finite)
        .collect())
}

/// Detects line segments in a gray image (row-major), longest first.
pub fn detect_segments(gray: &[f32], w: usize, h: usize, params: &LineParams) -> Result<Vec<Segment>> {
    params.validate()?;
    if w < 3 || h < 3 || gray.len() != w * h {
        return Ok(Vec::new());
    }
    let mut all = Vec::new();
    for &s in &params.scales {
        all.extend(lsd(gray, w, h, s)?);
    }
    if let Some(m) = &params.merge {
        all = merge_collinear(all, m);
    }
    all.retain(|s| s.length() >= params.min_length_px);
    sort_longest_first(&mut all);
    if params.max_segments > 0 {
        all.truncate(params.max_segments);
    }
    Ok(all)
}

/// Sorts by length descending with a total, coordinate-based tie-break (deterministic).
pub(crate) fn sort_longest_first(segs: &mut [Segment]) {
    segs.sort_by(|a, b| {
        b.length()
            .total_cmp(&a.length())
            .then(a.x_s.total_cmp(&b.x_s))
            .then(a.y_s.total_cmp(&b.y_s))
            .then(a.x_e.total_cmp(&b.x_e))
            .then(a.y_e.total_cmp(&b.y_e))
    });
}

/// Unit direction of a segment (`None` when degenerate).
fn direction(s: &Segment) -> Option<(f64, f64)> {
    let len = s.length();
    (len > 1e-9).then(|| ((s.x_e - s.x_s) / len, (s.y_e - s.y_s) / len))
}

/// Whether `b` is a fragment of the line `a` lies on (see [`MergeParams`]).
fn compatible(a: &Segment, b: &Segment, m: &MergeParams) -> bool {
    let (Some(da), Some(db)) = (direction(a), direction(b)) else { return false };
    // Cheap reject: bounding boxes further apart than the gap plus the offset.
    let pad = m.max_gap_px + m.max_offset_px;
    if a.x_s.min(a.x_e) - pad > b.x_s.max(b.x_e)
        || b.x_s.min(b.x_e) - pad > a.x_s.max(a.x_e)
        || a.y_s.min(a.y_e) - pad > b.y_s.max(b.y_e)
        || b.y_s.min(b.y_e) - pad > a.y_s.max(a.y_e)
    {
        return false;
    }
    let sin = (da.0 * db.1 - da.1 * db.0).abs();
    if sin > m.max_angle_deg.to_radians().sin() {
        return false;
    }
    let offset = |s: &Segment, d: (f64, f64), x: f64, y: f64| ((x - s.x_s) * d.1 - (y - s.y_s) * d.0).abs();
    if offset(a, da, b.x_s, b.y_s) > m.max_offset_px
        || offset(a, da, b.x_e, b.y_e) > m.max_offset_px
        || offset(b, db, a.x_s, a.y_s) > m.max_offset_px
        || offset(b, db, a.x_e, a.y_e) > m.max_offset_px
    {
        return false;
    }
    let along = |x: f64, y: f64| (x - a.x_s) * da.0 + (y - a.y_s) * da.1;
    let (t0, t1) = (along(b.x_s, b.y_s), along(b.x_e, b.y_e));
    let gap = (t0.min(t1) - a.length()).max(-t0.max(t1)).max(0.0);
    gap <= m.max_gap_px
}

/// One segment spanning both: the length-weighted mean direction through the length-weighted
/// centroid, endpoints at the extreme projections of the four endpoints. Keeps `a`'s orientation
/// (LSD orients a segment by the side its gradient points to).
fn merge_pair(a: &Segment, b: &Segment) -> Segment {
    let (la, lb) = (a.length(), b.length());
    let da = direction(a).unwrap_or((1.0, 0.0));
    let mut db = direction(b).unwrap_or(da);
    if da.0 * db.0 + da.1 * db.1 < 0.0 {
        db = (-db.0, -db.1);
    }
    let (mut dx, mut dy) = (la * da.0 + lb * db.0, la * da.1 + lb * db.1);
    let n = dx.hypot(dy);
    if n > 0.0 {
        dx /= n;
        dy /= n;
    } else {
        (dx, dy) = da;
    }
    let total = (la + lb).max(1e-12);
    let cx = (la * 0.5 * (a.x_s + a.x_e) + lb * 0.5 * (b.x_s + b.x_e)) / total;
    let cy = (la * 0.5 * (a.y_s + a.y_e) + lb * 0.5 * (b.y_s + b.y_e)) / total;
    let ts = [(a.x_s, a.y_s), (a.x_e, a.y_e), (b.x_s, b.y_s), (b.x_e, b.y_e)].map(|(x, y)| (x - cx) * dx + (y - cy) * dy);
    let t_min = ts.iter().copied().fold(f64::INFINITY, f64::min);
    let t_max = ts.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Segment {
        x_s: cx + t_min * dx,
        y_s: cy + t_min * dy,
        x_e: cx + t_max * dx,
        y_e: cy + t_max * dy,
        width: a.width.max(b.width),
        log_nfa: a.log_nfa.min(b.log_nfa),
    }
}

/// Greedily merges collinear fragments: longest first, each segment absorbs every compatible
/// remaining one, repeatedly, until nothing more joins it. Deterministic for a given input order.
pub fn merge_collinear(mut segs: Vec<Segment>, m: &MergeParams) -> Vec<Segment> {
    segs.retain(|s| s.is_finite() && s.length() > 1e-9);
    sort_longest_first(&mut segs);
    let mut alive = vec![true; segs.len()];
    let mut out = Vec::with_capacity(segs.len());
    for i in 0..segs.len() {
        if !alive[i] {
            continue;
        }
        alive[i] = false;
        let mut cur = segs[i];
        loop {
            let mut changed = false;
            for j in i + 1..segs.len() {
                if alive[j] && compatible(&cur, &segs[j], m) {
                    cur = merge_pair(&cur, &segs[j]);
                    alive[j] = false;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        out.push(cur);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fragments_with_a_small_gap_merge_and_far_ones_do_not() {
        let m = MergeParams::default();
        let segs = vec![
            Segment::new(0.0, 10.0, 30.0, 10.2),
            Segment::new(34.0, 10.3, 60.0, 10.5),
            // parallel but 5 px away: another line
            Segment::new(0.0, 15.0, 60.0, 15.0),
            // collinear but 20 px beyond the gap
            Segment::new(80.0, 10.6, 100.0, 10.8),
        ];
        let out = merge_collinear(segs, &m);
        assert_eq!(out.len(), 3, "{out:?}");
        let long = out.iter().find(|s| (s.y_s - 10.0).abs() < 1.0 && s.length() > 55.0).expect("merged segment");
        assert!((long.x_s.min(long.x_e) - 0.0).abs() < 0.1 && (long.x_s.max(long.x_e) - 60.0).abs() < 0.1, "{long:?}");
    }

    #[test]
    fn reversed_and_overlapping_duplicates_merge() {
        let m = MergeParams::default();
        let out = merge_collinear(vec![Segment::new(10.0, 10.0, 50.0, 50.0), Segment::new(45.0, 45.3, 20.0, 20.3)], &m);
        assert_eq!(out.len(), 1);
        assert!((out[0].length() - 40f64.hypot(40.0)).abs() < 0.5, "{:?}", out[0]);
    }

    #[test]
    fn crossing_lines_do_not_merge() {
        let out = merge_collinear(vec![Segment::new(0.0, 0.0, 40.0, 0.0), Segment::new(20.0, -20.0, 20.0, 20.0)], &MergeParams::default());
        assert_eq!(out.len(), 2);
    }
}
