//! Looking at frames: a turbo colour map for depth, line overlays and contact sheets.

use image::{Rgb, RgbImage};
use structmdc_features::{DepthMap, LineFeature};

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

/// One row per entry: the images of the entry side by side (e.g. colour, colour-mapped depth,
/// line overlay), all rows padded to the widest; 4-pixel dark gaps between tiles.
pub fn contact_sheet(rows: &[Vec<RgbImage>]) -> RgbImage {
    const GAP: u32 = 4;
    let row_w = |r: &Vec<RgbImage>| r.iter().map(|i| i.width() + GAP).sum::<u32>() + GAP;
    let row_h = |r: &Vec<RgbImage>| r.iter().map(|i| i.height()).max().unwrap_or(0) + GAP;
    let width = rows.iter().map(row_w).max().unwrap_or(GAP).max(1);
    let height = rows.iter().map(row_h).sum::<u32>() + GAP;
    let mut sheet = RgbImage::from_pixel(width, height, Rgb([24, 24, 24]));
    let mut y0 = GAP;
    for row in rows {
        let mut x0 = GAP;
        for img in row {
            image::imageops::replace(&mut sheet, img, x0 as i64, y0 as i64);
            x0 += img.width() + GAP;
        }
        y0 += row_h(row);
    }
    sheet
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
    fn contact_sheet_places_tiles() {
        let a = RgbImage::from_pixel(10, 5, Rgb([255, 0, 0]));
        let b = RgbImage::from_pixel(7, 8, Rgb([0, 255, 0]));
        let sheet = contact_sheet(&[vec![a.clone(), b.clone()], vec![b]]);
        assert_eq!(sheet.dimensions(), (4 + 10 + 4 + 7 + 4, 4 + 8 + 4 + 8 + 4));
        assert_eq!(sheet.get_pixel(4, 4).0, [255, 0, 0]);
        assert_eq!(sheet.get_pixel(18, 4).0, [0, 255, 0]);
        assert_eq!(sheet.get_pixel(4, 16).0, [0, 255, 0]);
    }
}
