//! A classical fill of the pixels a mesh does not cover: each takes the depth of its nearest
//! covered pixel. With it, the mesh becomes a dense map that can be scored on all pixels against
//! the networks, which predict everywhere (the mesh alone is 0 outside its hull).

use std::collections::VecDeque;

use structmdc_features::{DepthMap, Mask};

/// `depth` where `mask` is set; elsewhere the depth of the nearest covered pixel, nearest in
/// 8-connected steps (the chessboard distance), ties going to the covered pixel first in row-major
/// order (the search starts from the covered pixels in that order, so the result is deterministic).
/// Without any covered pixel the map is returned unchanged.
pub fn fill_nearest(depth: &DepthMap, mask: &Mask) -> DepthMap {
    assert_eq!((depth.width, depth.height), (mask.width, mask.height), "depth and mask sizes differ");
    let (w, h) = (depth.width as usize, depth.height as usize);
    let mut out = depth.clone();
    let mut reached: Vec<bool> = mask.data.clone();
    let mut queue: VecDeque<usize> = (0..w * h).filter(|&i| reached[i]).collect();
    while let Some(i) = queue.pop_front() {
        let (x, y) = ((i % w) as i64, (i / w) as i64);
        for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                continue;
            }
            let j = ny as usize * w + nx as usize;
            if !reached[j] {
                reached[j] = true;
                out.data[j] = out.data[i];
                queue.push_back(j);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask_of(w: u32, h: u32, on: impl Fn(u32, u32) -> bool) -> Mask {
        let mut m = Mask::empty(w, h);
        for y in 0..h {
            for x in 0..w {
                m.data[(y * w + x) as usize] = on(x, y);
            }
        }
        m
    }

    #[test]
    fn covered_pixels_keep_their_depth_and_the_rest_take_the_nearest() {
        // Left column at 1 m, right column at 3 m, nothing between: each pixel takes the nearer side.
        let (w, h) = (7, 3);
        let mask = mask_of(w, h, |x, _| x == 0 || x == w - 1);
        let mut depth = DepthMap::zeros(w, h);
        for y in 0..h {
            depth.data[(y * w) as usize] = 1.0;
            depth.data[(y * w + w - 1) as usize] = 3.0;
        }
        let filled = fill_nearest(&depth, &mask);
        for y in 0..h {
            let row: Vec<f32> = (0..w).map(|x| filled.data[(y * w + x) as usize]).collect();
            // x = 3 is 3 steps from both sides: the tie goes to the left column (first in row order).
            assert_eq!(row, [1.0, 1.0, 1.0, 1.0, 3.0, 3.0, 3.0], "row {y}");
        }
    }

    #[test]
    fn one_covered_pixel_fills_everything_and_none_changes_nothing() {
        let (w, h) = (5, 4);
        let mut depth = DepthMap::zeros(w, h);
        depth.data[7] = 2.5;
        let filled = fill_nearest(&depth, &mask_of(w, h, |x, y| (x, y) == (2, 1)));
        assert!(filled.data.iter().all(|&z| z == 2.5));
        let empty = fill_nearest(&depth, &Mask::empty(w, h));
        assert_eq!(empty.data, depth.data);
    }

    #[test]
    fn a_mesh_hull_becomes_dense_and_keeps_its_inside() {
        // A diamond-shaped "hull" at a depth ramp; outside it, depth is the hull's boundary depth.
        let (w, h) = (21, 15);
        let inside = |x: u32, y: u32| (x as i64 - 10).abs() + (y as i64 - 7).abs() <= 5;
        let mask = mask_of(w, h, inside);
        let mut depth = DepthMap::zeros(w, h);
        for y in 0..h {
            for x in 0..w {
                if inside(x, y) {
                    depth.data[(y * w + x) as usize] = 1.0 + x as f32 * 0.1;
                }
            }
        }
        let filled = fill_nearest(&depth, &mask);
        assert!(filled.data.iter().all(|&z| z > 0.0), "dense");
        for i in 0..(w * h) as usize {
            if mask.data[i] {
                assert_eq!(filled.data[i], depth.data[i]);
            }
        }
        // Far left of the hull, the nearest covered pixel is its left tip (x = 5): 1.5 m.
        assert_eq!(filled.data[(7 * w) as usize], 1.5);
        let (lo, hi) = (1.5f32, 2.5f32);
        assert!(filled.data.iter().all(|&z| (lo..=hi).contains(&z)), "only depths of the hull");
    }
}
