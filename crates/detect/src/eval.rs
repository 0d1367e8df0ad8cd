//! Pixel-based evaluation of a line detector against ground-truth segments.
//!
//! Both segment sets are rasterised (8-connected, one pixel per step along the major axis, pixel
//! centres at integers, clipped to the image). A detected line pixel is a true positive when a
//! GT line pixel lies within `tolerance_px` (Euclidean distance between pixel centres); recall is
//! the share of GT line pixels with a detected pixel within `tolerance_px`. This ignores how the
//! lines are split into segments, which is what matters for the mesh: where the constraints lie.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::Segment;

/// Precision and recall of detected line pixels at a tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LineScores {
    /// `true_positive_pixels / detected_pixels` (1 when nothing was detected).
    pub precision: f64,
    /// `matched_gt_pixels / gt_pixels` (1 when there is no ground truth).
    pub recall: f64,
    /// Harmonic mean of the two (0 when both are 0).
    pub f1: f64,
    pub tolerance_px: f64,
    pub detected_segments: usize,
    pub gt_segments: usize,
    pub detected_pixels: usize,
    pub gt_pixels: usize,
    /// Detected pixels with a GT pixel within tolerance.
    pub true_positive_pixels: usize,
    /// GT pixels with a detected pixel within tolerance.
    pub matched_gt_pixels: usize,
}

/// Marks the 8-connected pixels of each segment in a `w x h` mask (row-major).
pub fn rasterize_segments(segments: &[Segment], w: u32, h: u32) -> Vec<bool> {
    let (w, h) = (w as usize, h as usize);
    let mut mask = vec![false; w * h];
    for s in segments.iter().filter(|s| s.is_finite()) {
        let steps = (s.x_e - s.x_s).abs().max((s.y_e - s.y_s).abs()).ceil();
        // A segment absurdly far out would make this loop huge; nothing of it can be on screen
        // beyond a few image diagonals anyway.
        if steps > 64.0 * (w + h) as f64 {
            continue;
        }
        let steps = steps.max(1.0) as usize;
        for i in 0..=steps {
            let (x, y) = s.at(i as f64 / steps as f64);
            let (xr, yr) = (x.round(), y.round());
            if xr >= 0.0 && yr >= 0.0 && (xr as usize) < w && (yr as usize) < h {
                mask[yr as usize * w + xr as usize] = true;
            }
        }
    }
    mask
}

/// For each `true` pixel of `from`, whether a `true` pixel of `to` lies within `tol` pixels.
fn within(from: &[bool], to: &[bool], w: usize, h: usize, tol: f64) -> usize {
    let r = tol.max(0.0).floor() as i64;
    let offsets: Vec<(i64, i64)> =
        (-r..=r).flat_map(|dy| (-r..=r).map(move |dx| (dx, dy))).filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64) <= tol * tol).collect();
    let mut count = 0;
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            if !from[y as usize * w + x as usize] {
                continue;
            }
            let hit = offsets.iter().any(|&(dx, dy)| {
                let (xx, yy) = (x + dx, y + dy);
                xx >= 0 && yy >= 0 && xx < w as i64 && yy < h as i64 && to[yy as usize * w + xx as usize]
            });
            count += hit as usize;
        }
    }
    count
}

/// Scores `detected` against `ground_truth` on a `width x height` image (see the module docs).
pub fn evaluate_lines(detected: &[Segment], ground_truth: &[Segment], width: u32, height: u32, tolerance_px: f64) -> LineScores {
    let (w, h) = (width as usize, height as usize);
    let det = rasterize_segments(detected, width, height);
    let gt = rasterize_segments(ground_truth, width, height);
    let detected_pixels = det.iter().filter(|&&b| b).count();
    let gt_pixels = gt.iter().filter(|&&b| b).count();
    let tol = if tolerance_px.is_finite() { tolerance_px.max(0.0) } else { 0.0 };
    let true_positive_pixels = within(&det, &gt, w, h, tol);
    let matched_gt_pixels = within(&gt, &det, w, h, tol);
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    let precision = ratio(true_positive_pixels, detected_pixels);
    let recall = ratio(matched_gt_pixels, gt_pixels);
    let f1 = if precision + recall > 0.0 { 2.0 * precision * recall / (precision + recall) } else { 0.0 };
    LineScores {
        precision,
        recall,
        f1,
        tolerance_px: tol,
        detected_segments: detected.len(),
        gt_segments: ground_truth.len(),
        detected_pixels,
        gt_pixels,
        true_positive_pixels,
        matched_gt_pixels,
    }
}

/// Reads ground-truth segments from a JSON file: `structmdc-synth` writes
/// `data/<seq>/gt_lines/<ts>.json` as a lines-only features JSON (an object with a `lines` list of
/// `{x_s, y_s, z_s, x_e, y_e, z_e}`), which this reads; also accepted: a list of segments, or an object with a `lines` / `segments` list; each segment an object with
/// `x_s, y_s, x_e, y_e` (extra fields such as depths are ignored), or `x1, y1, x2, y2`, or an
/// array `[x_s, y_s, x_e, y_e, ...]`.
pub fn read_gt_segments_json(path: &Path) -> Result<Vec<Segment>, GtLinesError> {
    let text = std::fs::read_to_string(path).map_err(|e| GtLinesError { path: path.into(), message: e.to_string() })?;
    parse_gt_segments(&text).map_err(|message| GtLinesError { path: path.into(), message })
}

/// An unreadable or malformed ground-truth lines file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct GtLinesError {
    pub path: std::path::PathBuf,
    pub message: String,
}

/// Parses the shapes [`read_gt_segments_json`] accepts.
pub fn parse_gt_segments(text: &str) -> Result<Vec<Segment>, String> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| format!("invalid JSON: {e}"))?;
    let list = match &v {
        serde_json::Value::Array(a) => a,
        serde_json::Value::Object(o) => match o.get("lines").or_else(|| o.get("segments")) {
            Some(serde_json::Value::Array(a)) => a,
            _ => return Err("expected a list, or an object with a \"lines\" or \"segments\" list".into()),
        },
        _ => return Err("expected a list of segments".into()),
    };
    list.iter()
        .enumerate()
        .map(|(i, item)| {
            let num = |key: &str| item.get(key).and_then(serde_json::Value::as_f64);
            let coords = if let Some(a) = item.as_array() {
                (a.len() >= 4).then(|| [0, 1, 2, 3].map(|k| a[k].as_f64())).and_then(|c| Some([c[0]?, c[1]?, c[2]?, c[3]?]))
            } else {
                (|| Some([num("x_s")?, num("y_s")?, num("x_e")?, num("y_e")?]))()
                    .or_else(|| (|| Some([num("x1")?, num("y1")?, num("x2")?, num("y2")?]))())
            };
            coords
                .map(|[a, b, c, d]| Segment::new(a, b, c, d))
                .ok_or_else(|| format!("segment {i}: expected x_s, y_s, x_e, y_e (or x1..y2, or a 4-number array)"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_sets_score_one_and_a_shift_beyond_tolerance_scores_zero() {
        let gt = vec![Segment::new(5.0, 10.0, 50.0, 10.0)];
        let s = evaluate_lines(&gt, &gt, 64, 48, 2.0);
        assert_eq!((s.precision, s.recall, s.f1), (1.0, 1.0, 1.0));
        assert_eq!(s.gt_pixels, 46);
        let far = vec![Segment::new(5.0, 13.0, 50.0, 13.0)];
        let s = evaluate_lines(&far, &gt, 64, 48, 2.0);
        assert_eq!((s.precision, s.recall), (0.0, 0.0));
        let near = vec![Segment::new(5.0, 12.0, 50.0, 12.0)];
        assert_eq!(evaluate_lines(&near, &gt, 64, 48, 2.0).recall, 1.0);
    }

    #[test]
    fn half_length_detection_has_half_recall_full_precision() {
        let gt = vec![Segment::new(0.0, 20.0, 59.0, 20.0)];
        let det = vec![Segment::new(0.0, 20.0, 29.0, 20.0)];
        let s = evaluate_lines(&det, &gt, 64, 48, 2.0);
        assert_eq!(s.precision, 1.0);
        assert_eq!(s.matched_gt_pixels, 32); // 30 pixels plus 2 within tolerance past the end
        assert!((s.recall - 32.0 / 60.0).abs() < 1e-12);
    }

    #[test]
    fn gt_json_shapes() {
        let a = parse_gt_segments(r#"[{"x_s":1,"y_s":2,"x_e":3,"y_e":4,"z_s":1.0}]"#).unwrap();
        let b = parse_gt_segments(r#"{"lines":[[1,2,3,4]]}"#).unwrap();
        let c = parse_gt_segments(r#"{"segments":[{"x1":1,"y1":2,"x2":3,"y2":4}]}"#).unwrap();
        assert_eq!(a, b);
        assert_eq!(b, c);
        assert!(parse_gt_segments(r#"[{"x":1}]"#).is_err());
        // The synthetic generator writes a lines-only features JSON (structmdc-features' FrameFeatures).
        let mut frame = structmdc_features::FrameFeatures::new(64, 48, structmdc_features::Intrinsics::VOID);
        frame.lines.push(structmdc_features::LineFeature { x_s: 1.0, y_s: 2.0, z_s: 1.5, x_e: 3.0, y_e: 4.0, z_e: 2.5 });
        assert_eq!(parse_gt_segments(&serde_json::to_string(&frame).unwrap()).unwrap(), a);
        assert!(parse_gt_segments("nope").is_err());
    }
}
