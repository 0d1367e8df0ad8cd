//! Photometric reprojection check: warp a source frame into a target frame with the target's
//! depth and a relative pose (what the unsupervised loss does with the pose network's output),
//! and measure the intensity error on pixels visible in both.

use glam::{DMat4, DVec3};
use image::RgbImage;
use serde::{Deserialize, Serialize};
use structmdc_features::{sample_rgb_bilinear, DepthMap, Intrinsics};

/// Result of [`photometric_error`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WarpStats {
    /// Mean absolute error over the compared pixels and the three channels, intensities in [0, 1].
    pub mean_abs_error: f64,
    /// Pixels compared (valid target depth, projecting inside the source, not occluded there).
    pub pixels: usize,
    /// `pixels` over the target's pixel count.
    pub overlap: f64,
}

/// Target pixels visible in the source under `target_to_source` (target camera frame to source
/// camera frame, e.g. `pose_target.relative_to(&pose_source)`): valid target depth, landing at
/// least one pixel inside the source, and the moved depth agreeing with the source's depth there
/// within 2 % (otherwise the point is occluded in the source).
pub fn covisibility_mask(target_depth: &DepthMap, source_depth: &DepthMap, target_to_source: DMat4, k: &Intrinsics) -> Vec<bool> {
    let (w, h) = (target_depth.width, target_depth.height);
    let mut mask = vec![false; w as usize * h as usize];
    for y in 0..h {
        for x in 0..w {
            let z = target_depth.get(x, y) as f64;
            if z <= 0.0 {
                continue;
            }
            let p = target_to_source.transform_point3(k.back_project(x as f64, y as f64, z));
            let Some(q) = k.project(p) else { continue };
            if q.x < 1.0 || q.y < 1.0 || q.x > (source_depth.width - 2) as f64 || q.y > (source_depth.height - 2) as f64 {
                continue;
            }
            let zs = source_depth.get(q.x.round() as u32, q.y.round() as u32) as f64;
            mask[target_depth.index(x, y)] = zs > 0.0 && (zs - p.z).abs() <= 0.02 * p.z;
        }
    }
    mask
}

/// Warps `source` into the target view on the pixels of `mask`: each is back-projected with `k`
/// and the target depth, moved by `target_to_source`, projected into the source and sampled
/// bilinearly (what the unsupervised loss does with the pose network's output). Pixels landing
/// outside the source are skipped.
pub fn photometric_error_masked(
    target: &RgbImage,
    target_depth: &DepthMap,
    source: &RgbImage,
    target_to_source: DMat4,
    k: &Intrinsics,
    mask: &[bool],
) -> WarpStats {
    let (w, h) = (target.width(), target.height());
    let (mut sum, mut n) = (0.0, 0usize);
    for y in 0..h {
        for x in 0..w {
            let i = target_depth.index(x, y);
            let z = target_depth.data[i] as f64;
            if !mask.get(i).copied().unwrap_or(false) || z <= 0.0 {
                continue;
            }
            let p = target_to_source.transform_point3(k.back_project(x as f64, y as f64, z));
            let Some(q) = k.project(p) else { continue };
            if q.x < 0.0 || q.y < 0.0 || q.x > (source.width() - 1) as f64 || q.y > (source.height() - 1) as f64 {
                continue;
            }
            let s = sample_rgb_bilinear(source, q.x, q.y);
            let t = target.get_pixel(x, y).0;
            sum += (0..3).map(|c| (s[c] - t[c] as f64 / 255.0).abs()).sum::<f64>() / 3.0;
            n += 1;
        }
    }
    WarpStats { mean_abs_error: if n > 0 { sum / n as f64 } else { f64::NAN }, pixels: n, overlap: n as f64 / (w as f64 * h as f64) }
}

/// [`photometric_error_masked`] on the [`covisibility_mask`] of the same pose.
pub fn photometric_error(
    target: &RgbImage,
    target_depth: &DepthMap,
    source: &RgbImage,
    source_depth: &DepthMap,
    target_to_source: DMat4,
    k: &Intrinsics,
) -> WarpStats {
    let mask = covisibility_mask(target_depth, source_depth, target_to_source, k);
    photometric_error_masked(target, target_depth, source, target_to_source, k, &mask)
}

/// A rigid perturbation: rotation of `degrees` about `axis`, then translation by `t` (metres),
/// applied on the left of a transform (for wrong-pose baselines).
pub fn perturbation(axis: DVec3, degrees: f64, t: DVec3) -> DMat4 {
    DMat4::from_translation(t) * DMat4::from_axis_angle(axis.normalize(), degrees.to_radians())
}
