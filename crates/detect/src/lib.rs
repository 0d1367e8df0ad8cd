//! # structmdc-detect
//!
//! Feature extraction for datasets that ship no line-SLAM output (docs/method.md §3). The paper ran
//! UV-SLAM on VOID and sampled ground-truth depth at the front end's point and line features, at
//! most 150 a frame. We cannot run that SLAM, so dataset preparation detects the features in each
//! image and samples ground truth here:
//!
//! - **points**: Shi-Tomasi corners with OpenCV `goodFeaturesToTrack` semantics ([`corners`]):
//!   minimum eigenvalue of the Sobel structure tensor over a block, a quality level relative to
//!   the strongest response, 3x3 non-maximum suppression, a minimum distance (25 px) enforced
//!   greedily by response on a grid, and a maximum count. Written by hand: `imageproc` has no
//!   Shi-Tomasi detector (only FAST and Harris-free corner tests), and pulling OpenCV in is not an
//!   option for a pure-Rust build.
//! - **lines**: LSD line segments from the pure-Rust `lsdetect` crate ([`lines`]), run at one or
//!   more scales, followed by a merge of collinear fragments (LSD splits a long edge where noise
//!   or a corner interrupts the gradient orientation) and a minimum length.
//! - **depth sampling** from ground truth ([`sampling`]): points take the GT depth at their pixel;
//!   lines take endpoint depths from GT and are rejected when GT along the segment is not a
//!   straight 3D line (inverse depth linear in the image parameter), i.e. when they straddle a
//!   depth discontinuity, or when GT is invalid at the endpoints even after a small inward shrink.
//!   Every rejection is counted by reason in [`SamplingStats`].
//! - the **stored pool** ([`budget`]): features ranked (points by response, lines by length) and
//!   cut to what the feature budget ([`structmdc_features::FeatureBudget`], the paper's 150 by
//!   default) can give any variant: the first 150 points (P, KBNet), the first 150 lines, and the
//!   150 points and lines together that P+L and the mesh variants get; the budget's rule itself
//!   is `structmdc_features::select_features`,
//! - a pixel-based **evaluation** of line detectors against ground-truth segments ([`eval`]),
//! - small anti-aliased **synthetic scenes** with exact ground-truth segments ([`scene`]), used by
//!   the tests, the bench and the `line_recall` example.
//!
//! The entry points are [`detect_features`], [`sample_depth`] and the one-call
//! [`extract_features`]; everything is configured by the serde-able [`DetectConfig`], which
//! dataset preparation records next to the prepared data.
//!
//! Pixel convention: pixel centres at integer coordinates (as in `structmdc-features`, OpenCV
//! and VOID); pixel `(i, j)` covers `[i - 0.5, i + 0.5] x [j - 0.5, j + 0.5]`.

// Range checks are written `!(x > 0.0)` on purpose (a NaN fails them); `is_multiple_of` needs
// Rust 1.87, above the workspace's rust-version 1.85.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::manual_is_multiple_of)]

pub mod budget;
pub mod corners;
pub mod eval;
mod gray;
pub mod lines;
pub mod sampling;
pub mod scene;

use image::RgbImage;
use serde::{Deserialize, Serialize};
use structmdc_features::{DepthMap, FrameFeatures, Intrinsics, LineFeature};

pub use budget::{BudgetParams, FeatureBudget};
pub use corners::{Corner, CornerParams};
pub use eval::{evaluate_lines, LineScores};
pub use gray::luma;
pub use lines::{LineParams, MergeParams};
pub use sampling::{EndpointDepth, SamplingParams, SamplingStats};

/// Errors of feature extraction. Inputs come from files the caller names, so the errors say what
/// is wrong with the input rather than where it came from.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    #[error("invalid detection config: {0}")]
    Config(String),
    #[error("depth map is {depth_w}x{depth_h} but the image is {image_w}x{image_h}")]
    SizeMismatch { image_w: u32, image_h: u32, depth_w: u32, depth_h: u32 },
    #[error("depth map {width}x{height} holds {found} values, expected {expected}")]
    DepthLength { width: u32, height: u32, expected: usize, found: usize },
    #[error("line segment detector failed: {0}")]
    Lsd(String),
}

pub type Result<T, E = DetectError> = std::result::Result<T, E>;

/// A detected line segment in pixels: start `(x_s, y_s)`, end `(x_e, y_e)`, the LSD rectangle
/// `width` and the detection's `log_nfa` (natural log of the number of false alarms as reported
/// by `lsdetect`; more negative = more significant; a merged segment keeps its parts' minimum).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    pub x_s: f64,
    pub y_s: f64,
    pub x_e: f64,
    pub y_e: f64,
    #[serde(default)]
    pub width: f64,
    #[serde(default)]
    pub log_nfa: f64,
}

impl Segment {
    /// A segment between two pixels with no LSD attributes (width 1, log_nfa 0).
    pub fn new(x_s: f64, y_s: f64, x_e: f64, y_e: f64) -> Self {
        Self { x_s, y_s, x_e, y_e, width: 1.0, log_nfa: 0.0 }
    }
    /// Length in pixels.
    pub fn length(&self) -> f64 {
        (self.x_e - self.x_s).hypot(self.y_e - self.y_s)
    }
    /// Point at parameter `t` in [0, 1] from start to end.
    pub fn at(&self, t: f64) -> (f64, f64) {
        (self.x_s + t * (self.x_e - self.x_s), self.y_s + t * (self.y_e - self.y_s))
    }
    /// Whether all four coordinates are finite.
    pub fn is_finite(&self) -> bool {
        self.x_s.is_finite() && self.y_s.is_finite() && self.x_e.is_finite() && self.y_e.is_finite()
    }
    /// Euclidean distance from pixel `(x, y)` to the segment (not the infinite line).
    pub fn distance_to(&self, x: f64, y: f64) -> f64 {
        let (dx, dy) = (self.x_e - self.x_s, self.y_e - self.y_s);
        let len2 = dx * dx + dy * dy;
        let t = if len2 > 0.0 { (((x - self.x_s) * dx + (y - self.y_s) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
        let (px, py) = self.at(t);
        (x - px).hypot(y - py)
    }
}

impl From<&LineFeature> for Segment {
    fn from(l: &LineFeature) -> Self {
        Segment::new(l.x_s, l.y_s, l.x_e, l.y_e)
    }
}

impl From<LineFeature> for Segment {
    fn from(l: LineFeature) -> Self {
        Segment::from(&l)
    }
}

/// Everything detection, sampling and the budget are configured by. Every field has a default,
/// so a partial JSON config is valid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct DetectConfig {
    pub corners: CornerParams,
    pub lines: LineParams,
    pub sampling: SamplingParams,
    /// The budget the stored pool serves ([`budget`]): [`FeatureBudget::paper`] by default,
    /// [`FeatureBudget::unconstrained`] keeps every feature.
    pub budget: FeatureBudget,
}

impl DetectConfig {
    /// Checks every parameter's range, so detection never meets a NaN tolerance or a zero block.
    pub fn validate(&self) -> Result<()> {
        self.corners.validate()?;
        self.lines.validate()?;
        self.sampling.validate()?;
        budget::validate(&self.budget)
    }
}

/// The raw detections of one image, before depth sampling and the budget: corners sorted by
/// response (strongest first), segments sorted by length (longest first).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detections {
    pub width: u32,
    pub height: u32,
    pub corners: Vec<Corner>,
    pub segments: Vec<Segment>,
}

/// Detects Shi-Tomasi corners and LSD segments in an RGB image (converted to luma with the
/// BT.601 weights OpenCV's `cvtColor` uses).
pub fn detect_features(rgb: &RgbImage, cfg: &DetectConfig) -> Result<Detections> {
    cfg.validate()?;
    let (w, h) = rgb.dimensions();
    let gray = luma(rgb);
    let corners = corners::shi_tomasi(&gray, w as usize, h as usize, &cfg.corners);
    let segments = lines::detect_segments(&gray, w as usize, h as usize, &cfg.lines)?;
    Ok(Detections { width: w, height: h, corners, segments })
}

/// Samples ground-truth depth at the detections, rejects the inconsistent ones (counted by reason)
/// and keeps the ranked pool for `cfg.budget` ([`budget::select`]). Returns the frame's features
/// (points strongest first, lines longest first) and the counts.
pub fn sample_depth(
    detections: &Detections,
    gt_depth: &DepthMap,
    intrinsics: &Intrinsics,
    cfg: &DetectConfig,
) -> Result<(FrameFeatures, SamplingStats)> {
    cfg.validate()?;
    let expected = gt_depth.width as usize * gt_depth.height as usize;
    if gt_depth.data.len() != expected {
        return Err(DetectError::DepthLength { width: gt_depth.width, height: gt_depth.height, expected, found: gt_depth.data.len() });
    }
    if (gt_depth.width, gt_depth.height) != (detections.width, detections.height) {
        return Err(DetectError::SizeMismatch {
            image_w: detections.width,
            image_h: detections.height,
            depth_w: gt_depth.width,
            depth_h: gt_depth.height,
        });
    }
    let mut stats =
        SamplingStats { points_detected: detections.corners.len(), lines_detected: detections.segments.len(), ..Default::default() };
    let lines = sampling::sample_lines(&detections.segments, gt_depth, &cfg.sampling, &mut stats);
    let points = sampling::sample_points(&detections.corners, gt_depth, &cfg.sampling, &mut stats);
    let (points, lines) = budget::select(points, lines, &cfg.budget, &mut stats);
    stats.points_kept = points.len();
    stats.lines_kept = lines.len();
    let mut frame = FrameFeatures::new(detections.width, detections.height, *intrinsics);
    frame.points = points.into_iter().map(|p| p.feature).collect();
    frame.lines = lines.into_iter().map(|l| l.feature).collect();
    Ok((frame, stats))
}

/// One call: [`detect_features`] then [`sample_depth`].
pub fn extract_features(
    rgb: &RgbImage,
    gt_depth: &DepthMap,
    intrinsics: &Intrinsics,
    cfg: &DetectConfig,
) -> Result<(FrameFeatures, SamplingStats)> {
    let (w, h) = rgb.dimensions();
    if (gt_depth.width, gt_depth.height) != (w, h) {
        return Err(DetectError::SizeMismatch { image_w: w, image_h: h, depth_w: gt_depth.width, depth_h: gt_depth.height });
    }
    let detections = detect_features(rgb, cfg)?;
    sample_depth(&detections, gt_depth, intrinsics, cfg)
}
