//! Depth of detected features from ground truth, with rejection of the inconsistent ones.
//!
//! **Points** take the GT depth at their (nearest) pixel, or the median of the valid GT values in
//! a `(2r+1)^2` window around it when `point_median_radius = r > 0`; the centre pixel itself must be
//! valid either way (a corner on a hole of the depth sensor has no trustworthy depth).
//!
//! **Lines** (segments are first clipped to the image):
//! 1. GT is read at `n` evenly spaced samples along the segment, `n = min(line_samples, length + 1)`
//!    (at least 3). Each sample reads GT within `across_radius_px` pixels perpendicular to the
//!    line; where those values disagree by more than `max_rel_residual` the line is on a depth
//!    edge and takes the *nearest* surface (the minimum): an image line on an object boundary is
//!    the occluding contour of the nearer surface, and the detector's position is only good to
//!    about a pixel, so the plain pixel would flip between foreground and background along the
//!    line. Otherwise the sample is the GT at the pixel itself (or the closest valid one across).
//! 2. More than `max_invalid_fraction` invalid samples: rejected ([`LineReject::InvalidAlong`]).
//! 3. A straight 3D line seen by a pinhole camera has inverse depth linear in the image parameter
//!    `t`, so `1/z = a + b t` is fitted by least squares to the interior samples (those more than
//!    `endpoint_shrink_px` from either end, or all of them on a short line) and the relative
//!    residuals `|z_i - z_fit(t_i)| / z_fit(t_i)` are checked: a median above
//!    `median_rel_residual` or a maximum above `max_rel_residual` means the line straddles a depth
//!    discontinuity ([`LineReject::Discontinuity`]).
//! 4. Endpoints: LSD endpoints often sit on an edge (a corner of the object, the end of a
//!    boundary), where GT is missing or belongs to the surface behind. Each endpoint is moved
//!    inward in 1 px steps, up to `endpoint_shrink_px`, until its GT depth is valid and within
//!    `max_rel_residual` of the fit; the line feature then starts at the moved endpoint. No such
//!    position: rejected ([`LineReject::InvalidEndpoint`]). The endpoint depth is the GT value
//!    there ([`EndpointDepth::Gt`], default) or the fitted line's ([`EndpointDepth::Fit`]).

use serde::{Deserialize, Serialize};
use structmdc_features::{clip_segment, median, DepthMap, LineFeature, PointFeature, Rect};

use crate::{Corner, DetectError, Result, Segment};

/// Where a kept line's endpoint depths come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum EndpointDepth {
    /// The GT depth at the (possibly shrunk) endpoint, as the spec says.
    #[default]
    Gt,
    /// The fitted straight 3D line's depth there (smoother; GT noise averaged out).
    Fit,
}

/// Depth sampling tolerances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SamplingParams {
    /// GT at or below this is invalid, metres (0 = no depth).
    pub min_depth_m: f64,
    /// GT above this is invalid, metres (`None` = no upper bound).
    pub max_depth_m: Option<f64>,
    /// Point depth = median of valid GT in a `(2r+1)^2` window (0 = the pixel itself).
    pub point_median_radius: u32,
    /// Most samples read along a line.
    pub line_samples: usize,
    /// Each line sample reads GT this many pixels across the line (see the module docs).
    pub across_radius_px: u32,
    /// Largest fraction of line samples allowed to have no valid GT.
    pub max_invalid_fraction: f64,
    /// Largest median relative residual from the straight-3D-line fit.
    pub median_rel_residual: f64,
    /// Largest relative residual of any sample (and of the chosen endpoints).
    pub max_rel_residual: f64,
    /// How far each endpoint may move inward to find valid, consistent GT, pixels.
    pub endpoint_shrink_px: u32,
    pub endpoint_depth: EndpointDepth,
}

impl Default for SamplingParams {
    fn default() -> Self {
        Self {
            min_depth_m: 0.0,
            max_depth_m: None,
            point_median_radius: 0,
            line_samples: 32,
            across_radius_px: 1,
            max_invalid_fraction: 0.25,
            median_rel_residual: 0.02,
            max_rel_residual: 0.10,
            endpoint_shrink_px: 2,
            endpoint_depth: EndpointDepth::Gt,
        }
    }
}

impl SamplingParams {
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, v: f64| Err(DetectError::Config(format!("sampling.{name} out of range: {v}")));
        if !(self.min_depth_m >= 0.0 && self.min_depth_m.is_finite()) {
            return bad("min_depth_m", self.min_depth_m);
        }
        if let Some(m) = self.max_depth_m {
            if !(m > self.min_depth_m && m.is_finite()) {
                return bad("max_depth_m", m);
            }
        }
        if !(0.0..=1.0).contains(&self.max_invalid_fraction) {
            return bad("max_invalid_fraction", self.max_invalid_fraction);
        }
        if !(self.median_rel_residual >= 0.0 && self.median_rel_residual.is_finite()) {
            return bad("median_rel_residual", self.median_rel_residual);
        }
        if !(self.max_rel_residual >= 0.0 && self.max_rel_residual.is_finite()) {
            return bad("max_rel_residual", self.max_rel_residual);
        }
        if self.line_samples < 3 {
            return bad("line_samples", self.line_samples as f64);
        }
        if self.point_median_radius > 16 || self.across_radius_px > 16 || self.endpoint_shrink_px > 64 {
            return Err(DetectError::Config("sampling radii must be <= 16 px and endpoint_shrink_px <= 64".into()));
        }
        Ok(())
    }

    fn valid(&self, z: f32) -> bool {
        let z = z as f64;
        z.is_finite() && z > self.min_depth_m && self.max_depth_m.is_none_or(|m| z <= m)
    }
}

/// Why a line was not kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineReject {
    /// Non-finite, outside the image, or shorter than a pixel after clipping / shrinking.
    Degenerate,
    /// Too many samples along it without valid GT.
    InvalidAlong,
    /// GT along it is not a straight 3D line.
    Discontinuity,
    /// No valid, consistent GT within the allowed shrink of an endpoint.
    InvalidEndpoint,
}

/// Counts of sampling and the budget, per frame; add frames up with `+=`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct SamplingStats {
    pub points_detected: usize,
    pub points_kept: usize,
    pub points_rejected_out_of_image: usize,
    pub points_rejected_invalid_depth: usize,
    /// Points the budget's points-and-lines selection skips because a kept line passes within
    /// `point_line_min_distance_px`: information, not a drop (the stored pool keeps the first
    /// `max_features` points for the points-only variant; see [`crate::budget`]).
    pub points_rejected_near_line: usize,
    /// Points and lines left out of the stored pool (see [`crate::budget`]).
    pub points_over_budget: usize,
    pub lines_detected: usize,
    pub lines_kept: usize,
    pub lines_rejected_degenerate: usize,
    pub lines_rejected_invalid_along: usize,
    pub lines_rejected_discontinuity: usize,
    pub lines_rejected_invalid_endpoint: usize,
    pub lines_over_budget: usize,
    /// Kept lines whose start or end moved inward (counted once per line).
    pub lines_endpoints_shrunk: usize,
}

impl std::ops::AddAssign for SamplingStats {
    fn add_assign(&mut self, o: Self) {
        self.points_detected += o.points_detected;
        self.points_kept += o.points_kept;
        self.points_rejected_out_of_image += o.points_rejected_out_of_image;
        self.points_rejected_invalid_depth += o.points_rejected_invalid_depth;
        self.points_rejected_near_line += o.points_rejected_near_line;
        self.points_over_budget += o.points_over_budget;
        self.lines_detected += o.lines_detected;
        self.lines_kept += o.lines_kept;
        self.lines_rejected_degenerate += o.lines_rejected_degenerate;
        self.lines_rejected_invalid_along += o.lines_rejected_invalid_along;
        self.lines_rejected_discontinuity += o.lines_rejected_discontinuity;
        self.lines_rejected_invalid_endpoint += o.lines_rejected_invalid_endpoint;
        self.lines_over_budget += o.lines_over_budget;
        self.lines_endpoints_shrunk += o.lines_endpoints_shrunk;
    }
}

impl SamplingStats {
    fn count_line(&mut self, r: LineReject) {
        match r {
            LineReject::Degenerate => self.lines_rejected_degenerate += 1,
            LineReject::InvalidAlong => self.lines_rejected_invalid_along += 1,
            LineReject::Discontinuity => self.lines_rejected_discontinuity += 1,
            LineReject::InvalidEndpoint => self.lines_rejected_invalid_endpoint += 1,
        }
    }
}

/// A point with its depth and the detector's response (the budget ranks by it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledPoint {
    pub feature: PointFeature,
    pub response: f64,
}

/// A line with its endpoint depths; `length` is the image length of the kept (shrunk) segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledLine {
    pub feature: LineFeature,
    pub length: f64,
    pub shrunk: bool,
}

/// Nearest pixel of a position, `None` outside the image.
fn pixel(depth: &DepthMap, x: f64, y: f64) -> Option<(u32, u32)> {
    let (xr, yr) = (x.round(), y.round());
    (xr >= 0.0 && yr >= 0.0 && xr < depth.width as f64 && yr < depth.height as f64).then_some((xr as u32, yr as u32))
}

/// Depth of every corner; rejected ones counted. Output keeps the input order.
pub fn sample_points(corners: &[Corner], depth: &DepthMap, p: &SamplingParams, stats: &mut SamplingStats) -> Vec<SampledPoint> {
    let mut out = Vec::with_capacity(corners.len());
    let mut window = Vec::new();
    for c in corners {
        let Some((px, py)) = (c.x.is_finite() && c.y.is_finite()).then(|| pixel(depth, c.x, c.y)).flatten() else {
            stats.points_rejected_out_of_image += 1;
            continue;
        };
        let centre = depth.get(px, py);
        if !p.valid(centre) {
            stats.points_rejected_invalid_depth += 1;
            continue;
        }
        let z = if p.point_median_radius == 0 {
            centre as f64
        } else {
            let r = p.point_median_radius as i64;
            window.clear();
            for yy in (py as i64 - r).max(0)..=(py as i64 + r).min(depth.height as i64 - 1) {
                for xx in (px as i64 - r).max(0)..=(px as i64 + r).min(depth.width as i64 - 1) {
                    let v = depth.get(xx as u32, yy as u32);
                    if p.valid(v) {
                        window.push(v as f64);
                    }
                }
            }
            median(&mut window)
        };
        out.push(SampledPoint { feature: PointFeature::new(c.x, c.y, z), response: c.response });
    }
    out
}

/// Clips a segment to the pixel centres' hull `[0, w-1] x [0, h-1]` (every sample along it then
/// rounds to a pixel of the image); `None` when nothing is left.
fn clip(s: &Segment, w: u32, h: u32) -> Option<Segment> {
    let c = clip_segment((s.x_s, s.y_s), (s.x_e, s.y_e), &Rect::pixel_centres(w, h)?)?;
    let ((x_s, y_s), (x_e, y_e)) = (c.start, c.end);
    Some(Segment { x_s, y_s, x_e, y_e, ..*s })
}

/// GT at `(x, y)` read across the line (unit normal `(nx, ny)`, `r` pixels each side). When the
/// valid values there agree within `max_rel_residual`, the value nearest the centre (the centre
/// pixel itself when valid), so a slanted surface is read without bias; when they spread more, the
/// line lies on a depth edge and is the occluding contour of the nearer surface: the minimum.
fn across_depth(depth: &DepthMap, x: f64, y: f64, nx: f64, ny: f64, r: u32, p: &SamplingParams) -> Option<f64> {
    let at = |k: f64| pixel(depth, x + k * nx, y + k * ny).map(|(px, py)| depth.get(px, py)).filter(|&z| p.valid(z)).map(|z| z as f64);
    let (mut nearest, mut lo, mut hi) = (None, f64::INFINITY, 0.0f64);
    for k in 0..=r as i64 {
        let side = if k == 0 { vec![at(0.0)] } else { vec![at(k as f64), at(-(k as f64))] };
        for z in side.into_iter().flatten() {
            nearest.get_or_insert(z);
            lo = lo.min(z);
            hi = hi.max(z);
        }
    }
    let nearest = nearest?;
    Some(if hi - lo > p.max_rel_residual * lo { lo } else { nearest })
}

/// Samples one clipped line; returns the line feature or why it was rejected.
fn sample_line(s: &Segment, depth: &DepthMap, p: &SamplingParams) -> std::result::Result<SampledLine, LineReject> {
    let s = clip(s, depth.width, depth.height).ok_or(LineReject::Degenerate)?;
    let len = s.length();
    if !(len >= 1.0) {
        return Err(LineReject::Degenerate);
    }
    let (ux, uy) = ((s.x_e - s.x_s) / len, (s.y_e - s.y_s) / len);
    let (nx, ny) = (-uy, ux);
    let r = p.across_radius_px;

    let n = p.line_samples.min(len.floor() as usize + 1).max(3);
    let samples: Vec<(f64, Option<f64>)> = (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            let (x, y) = s.at(t);
            (t, across_depth(depth, x, y, nx, ny, r, p))
        })
        .collect();
    let valid: Vec<(f64, f64)> = samples.iter().filter_map(|&(t, z)| z.map(|z| (t, z))).collect();
    let invalid = n - valid.len();
    if invalid as f64 > p.max_invalid_fraction * n as f64 || valid.len() < 2 {
        return Err(LineReject::InvalidAlong);
    }

    // Fit 1/z = a + b t on the interior samples (endpoints are judged separately below).
    let margin = p.endpoint_shrink_px as f64 / len;
    let interior: Vec<(f64, f64)> = valid.iter().copied().filter(|&(t, _)| t > margin && t < 1.0 - margin).collect();
    let fit_set = if interior.len() >= 3 { &interior } else { &valid };
    let (a, b) = fit_inverse_depth(fit_set).ok_or(LineReject::Discontinuity)?;
    let z_fit = |t: f64| {
        let inv = a + b * t;
        (inv > 0.0).then(|| 1.0 / inv)
    };
    // The fitted line must stay in front of the camera over the whole segment.
    let (Some(_), Some(_)) = (z_fit(0.0), z_fit(1.0)) else { return Err(LineReject::Discontinuity) };
    let mut rel: Vec<f64> =
        fit_set.iter().map(|&(t, z)| (z - z_fit(t).unwrap_or(f64::INFINITY)).abs() / z_fit(t).unwrap_or(f64::INFINITY)).collect();
    let max_rel = rel.iter().copied().fold(0.0, f64::max);
    if !(max_rel <= p.max_rel_residual) || !(median(&mut rel) <= p.median_rel_residual) {
        return Err(LineReject::Discontinuity);
    }

    // Endpoints: walk inward until GT is valid and consistent with the fit.
    let endpoint = |from_start: bool| -> Option<(f64, f64, f64, bool)> {
        for k in 0..=p.endpoint_shrink_px {
            let d = k as f64;
            if 2.0 * d >= len {
                break;
            }
            let t = if from_start { d / len } else { 1.0 - d / len };
            let (x, y) = s.at(t);
            let Some(z) = across_depth(depth, x, y, nx, ny, r, p) else { continue };
            let zf = z_fit(t)?;
            if (z - zf).abs() <= p.max_rel_residual * zf {
                let z = match p.endpoint_depth {
                    EndpointDepth::Gt => z,
                    EndpointDepth::Fit => zf,
                };
                return Some((x, y, z, k > 0));
            }
        }
        None
    };
    let (x_s, y_s, z_s, shrunk_s) = endpoint(true).ok_or(LineReject::InvalidEndpoint)?;
    let (x_e, y_e, z_e, shrunk_e) = endpoint(false).ok_or(LineReject::InvalidEndpoint)?;
    let length = (x_e - x_s).hypot(y_e - y_s);
    if !(length >= 1.0) {
        return Err(LineReject::Degenerate);
    }
    Ok(SampledLine { feature: LineFeature { x_s, y_s, z_s, x_e, y_e, z_e }, length, shrunk: shrunk_s || shrunk_e })
}

/// Least squares `1/z = a + b t`; `None` when degenerate.
fn fit_inverse_depth(samples: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = samples.len() as f64;
    if samples.len() < 2 {
        return None;
    }
    let (mut st, mut sv, mut stt, mut stv) = (0.0, 0.0, 0.0, 0.0);
    for &(t, z) in samples {
        let v = 1.0 / z;
        st += t;
        sv += v;
        stt += t * t;
        stv += t * v;
    }
    let det = n * stt - st * st;
    if !(det.abs() > 1e-12) {
        return None;
    }
    let b = (n * stv - st * sv) / det;
    let a = (sv - b * st) / n;
    (a.is_finite() && b.is_finite()).then_some((a, b))
}

/// Depth of every segment; rejected ones counted by reason. Output keeps the input order.
pub fn sample_lines(segments: &[Segment], depth: &DepthMap, p: &SamplingParams, stats: &mut SamplingStats) -> Vec<SampledLine> {
    let mut out = Vec::with_capacity(segments.len());
    for s in segments {
        match sample_line(s, depth, p) {
            Ok(l) => out.push(l),
            Err(r) => stats.count_line(r),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_keeps_the_inside_part() {
        let c = clip(&Segment::new(-10.0, 5.0, 20.0, 5.0), 10, 10).unwrap();
        assert_eq!((c.x_s, c.x_e), (0.0, 9.0));
        assert!(clip(&Segment::new(-10.0, -5.0, 20.0, -5.0), 10, 10).is_none());
        assert!(clip(&Segment::new(f64::NAN, 0.0, 1.0, 1.0), 10, 10).is_none());
    }

    #[test]
    fn inverse_depth_fit_is_exact_on_a_straight_line() {
        let s: Vec<(f64, f64)> = (0..5).map(|i| i as f64 / 4.0).map(|t| (t, 1.0 / (0.5 + 0.25 * t))).collect();
        let (a, b) = fit_inverse_depth(&s).unwrap();
        assert!((a - 0.5).abs() < 1e-12 && (b - 0.25).abs() < 1e-12);
    }
}
