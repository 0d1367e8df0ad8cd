//! Drawing on images: line segments and feature overlays, clipped to the image.

use image::{Rgb, RgbImage};
use structmdc_features::{LineFeature, PointFeature};

/// Colour of point features in [`draw_features`].
pub const POINT_COLOR: [u8; 3] = [0, 255, 0];
/// Colour of line features in [`draw_features`].
pub const LINE_COLOR: [u8; 3] = [255, 0, 0];

/// Sets pixel `(x, y)` of `image` to `color` if it lies in the image.
pub fn put_pixel_clipped(image: &mut RgbImage, x: i64, y: i64, color: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u64) < image.width() as u64 && (y as u64) < image.height() as u64 {
        image.put_pixel(x as u32, y as u32, Rgb(color));
    }
}

/// The pixel whose square holds `(x, y)` (pixel centres at integer coordinates), if in the image;
/// positions on the far border (`x = width - 0.5`) belong to the last pixel.
fn pixel_of(x: f64, y: f64, width: u32, height: u32) -> Option<(u32, u32)> {
    if !x.is_finite() || !y.is_finite() {
        return None;
    }
    let (rx, ry) = ((x + 0.5).floor(), (y + 0.5).floor());
    let rx = if rx == width as f64 && x <= width as f64 - 0.5 { rx - 1.0 } else { rx };
    let ry = if ry == height as f64 && y <= height as f64 - 0.5 { ry - 1.0 } else { ry };
    (rx >= 0.0 && ry >= 0.0 && rx < width as f64 && ry < height as f64).then_some((rx as u32, ry as u32))
}

/// Calls `f(x, y)` for the 8-connected pixels of the segment `from -> to` that lie in a
/// `width x height` image, each once, in order from `from`. One sample per pixel step along the
/// major axis (a DDA), after clipping the segment to the image rectangle, so huge segments cost
/// no more than the image's diagonal. The same walk as `structmdc_raster::draw_line_pixels`,
/// without the depth.
pub fn segment_pixels(from: (f64, f64), to: (f64, f64), width: u32, height: u32, mut f: impl FnMut(u32, u32)) {
    let ((x0, y0), (x1, y1)) = (from, to);
    if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
        return;
    }
    let (dx, dy) = (x1 - x0, y1 - y0);
    let (xmin, xmax, ymin, ymax) = (-0.5, width as f64 - 0.5, -0.5, height as f64 - 0.5);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, x0 - xmin), (dx, xmax - x0), (-dy, y0 - ymin), (dy, ymax - y0)] {
        if p == 0.0 {
            if q < 0.0 {
                return;
            }
        } else if p < 0.0 {
            t0 = t0.max(q / p);
        } else {
            t1 = t1.min(q / p);
        }
    }
    if t0.is_nan() || t1.is_nan() || t0 > t1 {
        return;
    }
    let steps = ((t1 - t0) * dx.abs().max(dy.abs())).ceil();
    if !steps.is_finite() {
        return;
    }
    let n = steps.max(1.0) as u64;
    let mut last = None;
    for i in 0..=n {
        let t = t0 + (t1 - t0) * (i as f64 / n as f64);
        if let Some(p) = pixel_of(x0 + t * dx, y0 + t * dy, width, height) {
            if last != Some(p) {
                f(p.0, p.1);
                last = Some(p);
            }
        }
    }
}

/// Draws the segment `from -> to` onto `image` (1 pixel, 8-connected, `color`), clipped to the
/// image: the one segment drawer of the feature overlays and the loss curve.
pub fn draw_segment(image: &mut RgbImage, from: (f64, f64), to: (f64, f64), color: [u8; 3]) {
    let (w, h) = image.dimensions();
    segment_pixels(from, to, w, h, |x, y| image.put_pixel(x, y, Rgb(color)));
}

/// Draws `lines` onto `image` (1-pixel, `color`), clipped to the image.
pub fn draw_lines(image: &mut RgbImage, lines: &[LineFeature], color: [u8; 3]) {
    for l in lines {
        draw_segment(image, (l.x_s, l.y_s), (l.x_e, l.y_e), color);
    }
}

/// The image with features drawn over it: `lines` in red ([`LINE_COLOR`]), `points` as green
/// 3x3 dots ([`POINT_COLOR`]). Draws every feature it is given: pick the ones to show first (the
/// evaluation figures show those the mesh accepts).
pub fn draw_features(image: &RgbImage, points: &[PointFeature], lines: &[LineFeature]) -> RgbImage {
    let mut out = image.clone();
    draw_lines(&mut out, lines, LINE_COLOR);
    for p in points {
        let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
        for dy in -1..=1 {
            for dx in -1..=1 {
                put_pixel_clipped(&mut out, cx + dx, cy + dy, POINT_COLOR);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixels(from: (f64, f64), to: (f64, f64), w: u32, h: u32) -> Vec<(u32, u32)> {
        let mut v = Vec::new();
        segment_pixels(from, to, w, h, |x, y| v.push((x, y)));
        v
    }

    #[test]
    fn segments_are_8_connected_one_pixel_per_major_step_and_clipped() {
        // Shallow: one pixel per column, rows step by at most one.
        let p = pixels((0.0, 0.0), (9.0, 3.0), 20, 20);
        assert_eq!(p.len(), 10);
        assert_eq!((p[0], p[9]), ((0, 0), (9, 3)));
        for w in p.windows(2) {
            assert_eq!(w[1].0, w[0].0 + 1);
            assert!(w[1].1.abs_diff(w[0].1) <= 1);
        }
        // Steep and reversed.
        let p = pixels((2.0, 7.0), (1.0, 0.0), 20, 20);
        assert_eq!(p.len(), 8);
        assert_eq!((p[0], p[7]), ((2, 7), (1, 0)));
        // A single point, a segment across the image from far outside, one wholly outside, NaN.
        assert_eq!(pixels((3.2, 4.4), (3.2, 4.4), 10, 10), vec![(3, 4)]);
        let p = pixels((-1e12, 5.0), (1e12, 5.0), 10, 10);
        assert_eq!(p, (0..10).map(|x| (x, 5)).collect::<Vec<_>>());
        assert!(pixels((-5.0, -5.0), (-1.0, -9.0), 10, 10).is_empty());
        assert!(pixels((f64::NAN, 0.0), (1.0, 1.0), 10, 10).is_empty());
    }

    #[test]
    fn features_are_drawn_in_their_colours() {
        let img = RgbImage::new(12, 12);
        let line = LineFeature::new(PointFeature::new(1.0, 10.0, 1.0), PointFeature::new(10.0, 10.0, 1.0));
        let point = PointFeature::new(5.0, 3.0, 1.0);
        let out = draw_features(&img, &[point], &[line]);
        assert_eq!(out.get_pixel(1, 10).0, LINE_COLOR);
        assert_eq!(out.get_pixel(10, 10).0, LINE_COLOR);
        assert_eq!(out.get_pixel(0, 10).0, [0, 0, 0]);
        assert_eq!(out.get_pixel(4, 2).0, POINT_COLOR);
        assert_eq!(out.get_pixel(6, 4).0, POINT_COLOR);
        assert_eq!(out.get_pixel(7, 3).0, [0, 0, 0]);
    }
}
