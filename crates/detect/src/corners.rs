//! Shi-Tomasi corners with OpenCV `goodFeaturesToTrack` semantics, written by hand (`imageproc`
//! has no Shi-Tomasi / minimum-eigenvalue detector).
//!
//! 1. 3x3 Sobel gradients `Ix, Iy` (border: reflect-101, as OpenCV's `BORDER_DEFAULT`);
//! 2. structure tensor `[Sxx Sxy; Sxy Syy]` summed over a `block_size` x `block_size` window;
//! 3. response = its minimum eigenvalue `(a + c)/2 - sqrt(((a - c)/2)^2 + b^2)`;
//! 4. candidates: responses strictly above `quality_level * max_response` that equal the maximum
//!    of their 3x3 neighbourhood, excluding the one-pixel image border (as OpenCV);
//! 5. greedy by response (ties by row-major position, so the result is deterministic): accept a
//!    candidate unless an accepted corner lies closer than `min_distance_px` (a grid of cells of
//!    that size means only the 3x3 neighbouring cells are checked), stop at `max_corners`.
//!
//! The response scale differs from OpenCV's by a constant factor (OpenCV divides the Sobel by
//! `4 * block * 255`); only ratios to the maximum matter, so the corners are the same.

use serde::{Deserialize, Serialize};

use crate::{DetectError, Result};

/// A Shi-Tomasi corner: pixel position (integer pixel centres unless `subpixel`) and its response
/// (minimum eigenvalue of the structure tensor, gray levels squared).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Corner {
    pub x: f64,
    pub y: f64,
    pub response: f64,
}

/// Shi-Tomasi parameters, named after `goodFeaturesToTrack`'s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CornerParams {
    /// Most corners returned (strongest first). Larger than the feature budget on purpose: some
    /// corners fall on invalid ground truth and the budget picks among the rest.
    pub max_corners: usize,
    /// Minimum response relative to the strongest one, in (0, 1].
    pub quality_level: f64,
    /// Minimum Euclidean distance between returned corners, pixels (0 = none). 25 by default:
    /// the authors' UV-SLAM front end tracks up to 150 points at least 25 px apart, and the
    /// P variant (KBNet, the paper's 150-point baseline) gets the 150 strongest of these.
    pub min_distance_px: f64,
    /// Side of the window the structure tensor is summed over (odd, >= 1).
    pub block_size: usize,
    /// Refine positions to sub-pixel by a parabola through the response at the peak and its
    /// neighbours in x and in y. Off by default: `goodFeaturesToTrack` returns pixel centres.
    pub subpixel: bool,
}

impl Default for CornerParams {
    fn default() -> Self {
        Self { max_corners: 400, quality_level: 0.01, min_distance_px: 25.0, block_size: 3, subpixel: false }
    }
}

impl CornerParams {
    pub fn validate(&self) -> Result<()> {
        if !(self.quality_level > 0.0 && self.quality_level <= 1.0) {
            return Err(DetectError::Config(format!("corners.quality_level must be in (0, 1], got {}", self.quality_level)));
        }
        if !(self.min_distance_px >= 0.0 && self.min_distance_px.is_finite()) {
            return Err(DetectError::Config(format!("corners.min_distance_px must be finite and >= 0, got {}", self.min_distance_px)));
        }
        if self.block_size == 0 || self.block_size % 2 == 0 || self.block_size > 31 {
            return Err(DetectError::Config(format!("corners.block_size must be odd in 1..=31, got {}", self.block_size)));
        }
        Ok(())
    }
}

/// Reflect-101 index (`gfedcb|abcdefgh|gfedcba`), OpenCV's default border.
#[inline]
fn reflect101(i: isize, n: usize) -> usize {
    if n == 1 {
        return 0;
    }
    let n = n as isize;
    let period = 2 * n - 2;
    let mut i = i.rem_euclid(period);
    if i >= n {
        i = period - i;
    }
    i as usize
}

/// Reflect-101 index table for positions `-pad .. n + pad`: entry `i + pad` is the source index.
fn reflect_table(n: usize, pad: usize) -> Vec<usize> {
    (-(pad as isize)..(n + pad) as isize).map(|i| reflect101(i, n)).collect()
}

/// The minimum-eigenvalue (Shi-Tomasi) response of every pixel, row-major. Empty input gives an
/// empty map; non-finite gray values are treated as 0 so they cannot poison the maximum.
pub fn min_eigen_response(gray: &[f32], w: usize, h: usize, block_size: usize) -> Vec<f32> {
    if w == 0 || h == 0 || gray.len() != w * h {
        return Vec::new();
    }
    // Pad once by one pixel (reflect-101) so the Sobel loop has no border logic.
    let (rx, ry) = (reflect_table(w, 1), reflect_table(h, 1));
    let pw = w + 2;
    let mut padded = vec![0f32; pw * (h + 2)];
    for (py, &sy) in ry.iter().enumerate() {
        for (px, &sx) in rx.iter().enumerate() {
            let v = gray[sy * w + sx];
            padded[py * pw + px] = if v.is_finite() { v } else { 0.0 };
        }
    }
    let n = w * h;
    let (mut sxx, mut sxy, mut syy) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
    for y in 0..h {
        let (up, mid, down) = (&padded[y * pw..(y + 1) * pw], &padded[(y + 1) * pw..(y + 2) * pw], &padded[(y + 2) * pw..(y + 3) * pw]);
        for x in 0..w {
            // Column x of the image is column x + 1 of the padded rows.
            let gx = (up[x + 2] + 2.0 * mid[x + 2] + down[x + 2]) - (up[x] + 2.0 * mid[x] + down[x]);
            let gy = (down[x] + 2.0 * down[x + 1] + down[x + 2]) - (up[x] + 2.0 * up[x + 1] + up[x + 2]);
            let i = y * w + x;
            sxx[i] = gx * gx;
            sxy[i] = gx * gy;
            syy[i] = gy * gy;
        }
    }
    let sxx = box_sum(&sxx, w, h, block_size);
    let sxy = box_sum(&sxy, w, h, block_size);
    let syy = box_sum(&syy, w, h, block_size);
    (0..n)
        .map(|i| {
            let (a, b, c) = (sxx[i] as f64, sxy[i] as f64, syy[i] as f64);
            let half_diff = 0.5 * (a - c);
            // Rounding can make the smaller eigenvalue of a rank-one tensor slightly negative.
            (0.5 * (a + c) - (half_diff * half_diff + b * b).sqrt()).max(0.0) as f32
        })
        .collect()
}

/// Unnormalised `block x block` box sum with reflect-101 borders, separable.
fn box_sum(src: &[f32], w: usize, h: usize, block: usize) -> Vec<f32> {
    let r = block / 2;
    let (rx, ry) = (reflect_table(w, r), reflect_table(h, r));
    let mut tmp = vec![0f32; w * h];
    for y in 0..h {
        let row = &src[y * w..(y + 1) * w];
        for x in 0..w {
            tmp[y * w + x] = rx[x..=x + 2 * r].iter().map(|&i| row[i]).sum();
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        let dst = &mut out[y * w..(y + 1) * w];
        for &sy in &ry[y..=y + 2 * r] {
            for (d, s) in dst.iter_mut().zip(&tmp[sy * w..(sy + 1) * w]) {
                *d += s;
            }
        }
    }
    out
}

/// Shi-Tomasi corners of a gray image (row-major, `w * h` values), strongest first.
pub fn shi_tomasi(gray: &[f32], w: usize, h: usize, params: &CornerParams) -> Vec<Corner> {
    if w < 3 || h < 3 || gray.len() != w * h || params.max_corners == 0 {
        return Vec::new();
    }
    let eig = min_eigen_response(gray, w, h, params.block_size);
    let max = eig.iter().copied().fold(0f32, f32::max);
    if !(max > 0.0) {
        return Vec::new();
    }
    let threshold = (max as f64 * params.quality_level) as f32;
    let mut candidates: Vec<(f32, usize)> = Vec::new();
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            let v = eig[i];
            if v <= threshold {
                continue;
            }
            let is_max = (y - 1..=y + 1).all(|yy| (x - 1..=x + 1).all(|xx| eig[yy * w + xx] <= v));
            if is_max {
                candidates.push((v, i));
            }
        }
    }
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));

    let min_d = params.min_distance_px;
    let cell = min_d.max(1.0);
    let gw = ((w as f64 / cell).ceil() as usize).max(1);
    let gh = ((h as f64 / cell).ceil() as usize).max(1);
    let mut grid: Vec<Vec<(f64, f64)>> = vec![Vec::new(); gw * gh];
    let mut out = Vec::new();
    for (v, i) in candidates {
        let (x, y) = ((i % w) as f64, (i / w) as f64);
        if min_d > 0.0 {
            let (cx, cy) = ((x / cell) as usize, (y / cell) as usize);
            let too_close = (cy.saturating_sub(1)..=(cy + 1).min(gh - 1)).any(|gy| {
                (cx.saturating_sub(1)..=(cx + 1).min(gw - 1))
                    .any(|gx| grid[gy * gw + gx].iter().any(|&(px, py)| (px - x).powi(2) + (py - y).powi(2) < min_d * min_d))
            });
            if too_close {
                continue;
            }
            grid[cy * gw + cx].push((x, y));
        }
        let (mut cx, mut cy) = (x, y);
        if params.subpixel {
            let (xi, yi) = (i % w, i / w);
            cx += parabola_offset(eig[i - 1], v, eig[i + 1]);
            cy += parabola_offset(eig[(yi - 1) * w + xi], v, eig[(yi + 1) * w + xi]);
        }
        out.push(Corner { x: cx, y: cy, response: v as f64 });
        if out.len() >= params.max_corners {
            break;
        }
    }
    out
}

/// Offset of the vertex of the parabola through `(-1, l), (0, c), (1, r)`, clamped to half a pixel.
fn parabola_offset(l: f32, c: f32, r: f32) -> f64 {
    let denom = (l - 2.0 * c + r) as f64;
    if denom < 0.0 {
        (0.5 * (l - r) as f64 / denom).clamp(-0.5, 0.5)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect101_matches_opencv() {
        let got: Vec<usize> = (-3..8).map(|i| reflect101(i, 5)).collect();
        assert_eq!(got, vec![3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1]);
        assert_eq!(reflect101(-4, 1), 0);
    }

    #[test]
    fn box_sum_of_ones_is_block_area() {
        let s = box_sum(&[1.0; 20], 5, 4, 3);
        assert!(s.iter().all(|&v| v == 9.0));
    }

    #[test]
    fn parabola_vertex() {
        // y = -(x - 0.25)^2 sampled at -1, 0, 1.
        let f = |x: f64| -(x - 0.25f64).powi(2) as f32;
        assert!((parabola_offset(f(-1.0), f(0.0), f(1.0)) - 0.25).abs() < 1e-6);
        assert_eq!(parabola_offset(1.0, 1.0, 1.0), 0.0);
    }
}
