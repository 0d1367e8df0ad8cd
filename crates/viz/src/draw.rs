//! Drawing on images: line segments and feature overlays, clipped to the image.

use image::{Rgb, RgbImage};
use structmdc_features::{LineFeature, PointFeature};

/// Colour of point features in [`draw_features`].
pub const POINT_COLOR: [u8; 3] = [0, 255, 0];
/// Colour of line features in [`draw_features`].
pub const LINE_COLOR: [u8; 3] = [255, 0, 0];

/// Draws `lines` onto `image` (1-pixel, `color`), clipped to the image.
pub fn draw_lines(image: &mut RgbImage, lines: &[LineFeature], color: [u8; 3]) {
    let (w, h) = image.dimensions();
    for l in lines {
        let n = (l.length().ceil() as usize).max(1) * 2;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (l.x_s + (l.x_e - l.x_s) * t, l.y_s + (l.y_e - l.y_s) * t);
            let (xi, yi) = (x.round(), y.round());
            if xi >= 0.0 && yi >= 0.0 && (xi as u32) < w && (yi as u32) < h {
                image.put_pixel(xi as u32, yi as u32, Rgb(color));
            }
        }
    }
}

/// The image with features drawn over it: `lines` in red ([`LINE_COLOR`]), `points` as green
/// 3x3 dots ([`POINT_COLOR`]). Draws every feature it is given: pick the ones to show first (the
/// evaluation figures show those the mesh accepts).
pub fn draw_features(image: &RgbImage, points: &[PointFeature], lines: &[LineFeature]) -> RgbImage {
    let mut out = image.clone();
    let (w, h) = image.dimensions();
    draw_lines(&mut out, lines, LINE_COLOR);
    for p in points {
        let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (x, y) = (cx + dx, cy + dy);
                if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                    out.put_pixel(x as u32, y as u32, Rgb(POINT_COLOR));
                }
            }
        }
    }
    out
}
