//! VIO-like sparse depth: the points a visual-inertial odometry front end would track —
//! projected 3D corners of the geometry and well-textured spots (Shi-Tomasi corner response,
//! spread over a grid as feature trackers do) — with depth taken from the ground truth.

use rand::Rng;
use structmdc_features::{DepthMap, PointFeature};

use crate::render::RenderedFrame;

/// Minimum eigenvalue of the 5x5-summed structure tensor of the grey image (Shi-Tomasi).
fn corner_response(frame: &RenderedFrame) -> Vec<f32> {
    let (w, h) = (frame.rgb.width() as usize, frame.rgb.height() as usize);
    let grey: Vec<f32> = frame.rgb.pixels().map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0).collect();
    let at = |x: usize, y: usize| grey[y * w + x];
    let mut ixx = vec![0f32; w * h];
    let mut iyy = vec![0f32; w * h];
    let mut ixy = vec![0f32; w * h];
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let gx =
                (at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1)) - (at(x - 1, y - 1) + 2.0 * at(x - 1, y) + at(x - 1, y + 1));
            let gy =
                (at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1)) - (at(x - 1, y - 1) + 2.0 * at(x, y - 1) + at(x + 1, y - 1));
            let i = y * w + x;
            ixx[i] = gx * gx;
            iyy[i] = gy * gy;
            ixy[i] = gx * gy;
        }
    }
    let box5 = |src: &[f32]| -> Vec<f32> {
        // Separable 5-tap box sum.
        let mut tmp = vec![0f32; w * h];
        for y in 0..h {
            for x in 2..w.saturating_sub(2) {
                tmp[y * w + x] = (x - 2..=x + 2).map(|k| src[y * w + k]).sum();
            }
        }
        let mut out = vec![0f32; w * h];
        for y in 2..h.saturating_sub(2) {
            for x in 0..w {
                out[y * w + x] = (y - 2..=y + 2).map(|k| tmp[k * w + x]).sum();
            }
        }
        out
    };
    let (sxx, syy, sxy) = (box5(&ixx), box5(&iyy), box5(&ixy));
    (0..w * h)
        .map(|i| {
            let (a, b, c) = (sxx[i], syy[i], sxy[i]);
            0.5 * (a + b - ((a - b) * (a - b) + 4.0 * c * c).sqrt())
        })
        .collect()
}

/// Picks up to `density` VIO-like points of `frame`, returned in the order chosen: visible
/// geometry corners first (up to a third of the budget), then the strongest texture corners, one
/// per grid cell, at least a few pixels apart. `rng` breaks ties (a small jitter on the response),
/// so the selection is a deterministic function of the frame and the rng state.
pub fn vio_points(frame: &RenderedFrame, density: usize, rng: &mut impl Rng) -> Vec<PointFeature> {
    let (w, h) = (frame.depth.width as usize, frame.depth.height as usize);
    if density == 0 || w < 8 || h < 8 {
        return Vec::new();
    }
    let min_dist = (4.0 * w as f64 / 640.0).max(2.0);
    let mut chosen: Vec<PointFeature> = Vec::with_capacity(density);
    let far_enough =
        |chosen: &[PointFeature], x: f64, y: f64| chosen.iter().all(|p| (p.x - x).powi(2) + (p.y - y).powi(2) >= min_dist * min_dist);
    let take = |chosen: &mut Vec<PointFeature>, x: usize, y: usize| {
        let z = frame.depth.get(x as u32, y as u32);
        if z > 0.0 && far_enough(chosen, x as f64, y as f64) {
            chosen.push(PointFeature::new(x as f64, y as f64, z as f64));
        }
    };
    // Geometry corners: the structure a VIO tracks best; shuffled so the budget is not biased.
    let mut corners: Vec<(usize, usize)> =
        frame.corners.iter().map(|c| (c.x.round() as usize, c.y.round() as usize)).filter(|&(x, y)| x < w && y < h).collect();
    for i in (1..corners.len()).rev() {
        corners.swap(i, rng.gen_range(0..=i));
    }
    for (x, y) in corners {
        if chosen.len() >= density / 3 {
            break;
        }
        take(&mut chosen, x, y);
    }
    // Texture corners: best response per grid cell, strongest cells first.
    let response = corner_response(frame);
    let cells_x = ((density as f64 * w as f64 / h as f64).sqrt().ceil() as usize).max(1);
    let cells_y = ((density as f64 * h as f64 / w as f64).sqrt().ceil() as usize).max(1);
    let mut best: Vec<(f32, usize, usize)> = Vec::with_capacity(cells_x * cells_y);
    for cy in 0..cells_y {
        for cx in 0..cells_x {
            let (x0, x1) = (cx * w / cells_x, ((cx + 1) * w / cells_x).min(w));
            let (y0, y1) = (cy * h / cells_y, ((cy + 1) * h / cells_y).min(h));
            let mut cell_best = (0f32, 0usize, 0usize);
            for y in y0.max(3)..y1.min(h - 3) {
                for x in x0.max(3)..x1.min(w - 3) {
                    let r = response[y * w + x];
                    if r > cell_best.0 {
                        cell_best = (r, x, y);
                    }
                }
            }
            if cell_best.0 > 1e-3 {
                best.push((cell_best.0 * (1.0 + 0.05 * rng.gen::<f32>()), cell_best.1, cell_best.2));
            }
        }
    }
    best.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    for (_, x, y) in best {
        if chosen.len() >= density {
            break;
        }
        take(&mut chosen, x, y);
    }
    chosen
}

/// Sparse depth map holding `points` (at their integer pixels) with their depth.
pub fn sparse_depth_map(points: &[PointFeature], width: u32, height: u32) -> DepthMap {
    let mut d = DepthMap::zeros(width, height);
    for p in points {
        let (x, y) = (p.x.round(), p.y.round());
        if x >= 0.0 && y >= 0.0 && (x as u32) < width && (y as u32) < height && p.z > 0.0 {
            d.set(x as u32, y as u32, p.z as f32);
        }
    }
    d
}
