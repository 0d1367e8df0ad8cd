//! Colour maps: Turbo for depth, "hot" for error, and the scales they are drawn on.

use image::{Rgb, RgbImage};
use structmdc_features::DepthMap;

/// Where an error tile has no ground truth.
const NO_DATA: [u8; 3] = [48, 48, 48];

/// Google's Turbo colour map, polynomial approximation (Mikhailov 2019), `t` in [0, 1].
pub fn turbo(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0) as f64;
    let r = 0.13572138 + t * (4.61539260 + t * (-42.66032258 + t * (132.13108234 + t * (-152.94239396 + t * 59.28637943))));
    let g = 0.09140261 + t * (2.19418839 + t * (4.84296658 + t * (-14.18503333 + t * (4.27729857 + t * 2.82956604))));
    let b = 0.10667330 + t * (12.64194608 + t * (-60.58204836 + t * (110.36276771 + t * (-89.90310912 + t * 27.34824973))));
    let q = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [q(r), q(g), q(b)]
}

/// Depth as a Turbo image: `min` blue .. `max` red; 0 (no depth) black.
pub fn colormap_depth(depth: &DepthMap, min: f32, max: f32) -> RgbImage {
    let span = (max - min).max(1e-6);
    RgbImage::from_fn(depth.width, depth.height, |x, y| {
        let z = depth.get(x, y);
        if z > 0.0 && z.is_finite() {
            Rgb(turbo((z - min) / span))
        } else {
            Rgb([0, 0, 0])
        }
    })
}

/// Black -> red -> yellow -> white ("hot"), `t` in [0, 1]: the error map, distinct from the depth map.
pub fn hot(t: f32) -> [u8; 3] {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 1.0 };
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [q(3.0 * t), q(3.0 * t - 1.0), q(3.0 * t - 2.0)]
}

/// The `p`-quantile (0..1) of `values` (sorted in place; empty: `None`).
pub fn quantile(values: &mut [f32], p: f64) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let i = ((values.len() - 1) as f64 * p.clamp(0.0, 1.0)).round() as usize;
    Some(values[i])
}

/// The shared depth scale of a frame: 1st..99th percentile of the in-range ground truth,
/// or `(min_depth, max_depth)` where there is none.
pub fn depth_scale(ground_truth: &DepthMap, min_depth: f64, max_depth: f64) -> [f32; 2] {
    let (lo, hi) = (min_depth as f32, max_depth as f32);
    let mut v: Vec<f32> = ground_truth.data.iter().copied().filter(|&g| g > lo && g < hi).collect();
    match (quantile(&mut v, 0.01), quantile(&mut v, 0.99)) {
        (Some(a), Some(b)) if b > a => [a, b],
        (Some(a), _) => [a * 0.9, a * 1.1],
        _ => [lo, hi],
    }
}

/// Absolute error `|p - g|` where the ground truth is in range, else `None`.
pub fn abs_error(prediction: &DepthMap, ground_truth: &DepthMap, min_depth: f64, max_depth: f64) -> Vec<Option<f32>> {
    let (lo, hi) = (min_depth as f32, max_depth as f32);
    prediction
        .data
        .iter()
        .zip(&ground_truth.data)
        .map(|(&p, &g)| (g > lo && g < hi).then(|| if p.is_finite() { (p - g).abs() } else { g }))
        .collect()
}

/// The error tile: `hot` over `[0, high]`, grey where there is no ground truth.
pub fn colormap_error(error: &[Option<f32>], width: u32, height: u32, high: f32) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| match error[y as usize * width as usize + x as usize] {
        Some(e) => Rgb(hot(e / high.max(1e-6))),
        None => Rgb(NO_DATA),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turbo_runs_blue_to_red_and_zero_is_black() {
        let lo = turbo(0.1);
        let hi = turbo(0.9);
        assert!(lo[2] > lo[0] && hi[0] > hi[2], "{lo:?} {hi:?}");
        let d = DepthMap::from_vec(3, 1, vec![0.0, 1.0, 5.0]);
        let img = colormap_depth(&d, 1.0, 5.0);
        assert_eq!(img.get_pixel(0, 0).0, [0, 0, 0]);
        assert_eq!(img.get_pixel(1, 0).0, turbo(0.0));
        assert_eq!(img.get_pixel(2, 0).0, turbo(1.0));
    }

    #[test]
    fn maps_and_scales() {
        assert_eq!(hot(0.0), [0, 0, 0]);
        assert_eq!(hot(1.0), [255, 255, 255]);
        assert_eq!(hot(f32::NAN), [255, 255, 255]);
        let gt = DepthMap::from_vec(4, 1, vec![0.0, 1.0, 2.0, 9.0]);
        assert_eq!(depth_scale(&gt, 0.2, 5.0), [1.0, 2.0]);
        assert_eq!(depth_scale(&DepthMap::zeros(2, 2), 0.2, 5.0), [0.2, 5.0]);
        let p = DepthMap::from_vec(4, 1, vec![3.0, 1.5, f32::NAN, 1.0]);
        assert_eq!(abs_error(&p, &gt, 0.2, 5.0), vec![None, Some(0.5), Some(2.0), None]);
    }
}
