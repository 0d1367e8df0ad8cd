//! Composing pictures: titled tiles, colour bars and contact sheets.

use image::{Rgb, RgbImage};

use crate::font::{draw_text, line_height, text_width};

const TITLE_BG: [u8; 3] = [24, 24, 24];
const TEXT: [u8; 3] = [235, 235, 235];

/// The font scale for labels on a tile `tile_width` pixels wide: 1 up to 439 pixels, at most 4.
pub fn text_scale(tile_width: u32) -> u32 {
    (tile_width / 220).clamp(1, 4)
}

/// `tile` with `title` in a strip above it (cut to the tile's width).
pub fn titled(tile: &RgbImage, title: &str) -> RgbImage {
    let s = text_scale(tile.width());
    let strip = line_height(s) + 4 * s;
    let mut out = RgbImage::from_pixel(tile.width(), tile.height() + strip, Rgb(TITLE_BG));
    image::imageops::replace(&mut out, tile, 0, strip as i64);
    let fit = (tile.width() / (6 * s)).max(1) as usize;
    let text: String = title.chars().take(fit).collect();
    draw_text(&mut out, 2 * s as i64, 2 * s as i64, &text, s, TEXT);
    out
}

/// A vertical colour bar `height` tall for `map` over `[low, high]` (top = high), labelled at
/// the top, middle and bottom with the value and `unit`, with `title` in a strip above it. The
/// text is sized as [`titled`] sizes it on a tile `scale_from` pixels wide.
pub fn colour_bar(map: fn(f32) -> [u8; 3], low: f32, high: f32, unit: &str, height: u32, scale_from: u32, title: &str) -> RgbImage {
    let s = text_scale(scale_from);
    let bar_w = 10 * s;
    let labels = [high, 0.5 * (low + high), low].map(|v| format!("{v:.2} {unit}"));
    let label_w = labels.iter().map(|l| text_width(l, s)).max().unwrap_or(0);
    let width = (bar_w + 4 * s + label_w + 2 * s).max(text_width(title, s) + 4 * s);
    let mut bar = RgbImage::from_pixel(width, height.max(1), Rgb(TITLE_BG));
    let h = height.max(2);
    for y in 0..height {
        let t = 1.0 - y as f32 / (h - 1) as f32;
        for x in 0..bar_w {
            bar.put_pixel(x, y, Rgb(map(t)));
        }
    }
    let lh = line_height(s) as i64;
    let ys = [0, height as i64 / 2 - lh / 2, height as i64 - lh];
    for (label, y) in labels.iter().zip(ys) {
        draw_text(&mut bar, (bar_w + 4 * s) as i64, y.max(0), label, s, TEXT);
    }
    let strip = line_height(s) + 4 * s;
    let mut out = RgbImage::from_pixel(width, bar.height() + strip, Rgb(TITLE_BG));
    image::imageops::replace(&mut out, &bar, 0, strip as i64);
    draw_text(&mut out, 2 * s as i64, 2 * s as i64, title, s, TEXT);
    out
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
    use crate::colormap::turbo;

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

    #[test]
    fn colour_bar_runs_from_high_at_top_to_low_at_bottom() {
        let bar = colour_bar(turbo, 1.0, 3.0, "m", 50, 100, "depth");
        let strip = bar.height() - 50;
        assert_eq!(bar.get_pixel(0, strip).0, turbo(1.0));
        assert_eq!(bar.get_pixel(0, bar.height() - 1).0, turbo(0.0));
        assert!(bar.width() > 10);
    }
}
