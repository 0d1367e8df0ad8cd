//! A 5x7 bitmap font for tile titles, colour-bar labels and the loss curve's labels, at any integer
//! scale, flat or turned up for y-axis titles. Upper and lower case are distinct, so units print as
//! written ("mm", "m", not "MM" and mega). Written by hand: a text-rendering crate would bring a
//! TrueType font and a rasteriser for a few dozen short labels.

use image::RgbImage;

use crate::draw::put_pixel_clipped;

/// Rows of a glyph, 5 bits each (bit 4 = leftmost column).
fn glyph(c: char) -> [u8; 7] {
    match c {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        // Lower case: x-height of 5 rows; g, p, q and y sit a row higher to fit their tails.
        'a' => [0, 0, 0x0E, 0x01, 0x0F, 0x11, 0x0F],
        'b' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1E],
        'c' => [0, 0, 0x0E, 0x10, 0x10, 0x11, 0x0E],
        'd' => [0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F],
        'e' => [0, 0, 0x0E, 0x11, 0x1F, 0x10, 0x0E],
        'f' => [0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08],
        'g' => [0, 0x0F, 0x11, 0x11, 0x0F, 0x01, 0x0E],
        'h' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11],
        'i' => [0x04, 0, 0x0C, 0x04, 0x04, 0x04, 0x0E],
        'j' => [0x02, 0, 0x06, 0x02, 0x02, 0x12, 0x0C],
        'k' => [0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12],
        'l' => [0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'm' => [0, 0, 0x1A, 0x15, 0x15, 0x11, 0x11],
        'n' => [0, 0, 0x16, 0x19, 0x11, 0x11, 0x11],
        'o' => [0, 0, 0x0E, 0x11, 0x11, 0x11, 0x0E],
        'p' => [0, 0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10],
        'q' => [0, 0x0F, 0x11, 0x11, 0x0F, 0x01, 0x01],
        'r' => [0, 0, 0x16, 0x19, 0x10, 0x10, 0x10],
        's' => [0, 0, 0x0F, 0x10, 0x0E, 0x01, 0x1E],
        't' => [0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06],
        'u' => [0, 0, 0x11, 0x11, 0x11, 0x13, 0x0D],
        'v' => [0, 0, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'w' => [0, 0, 0x11, 0x11, 0x15, 0x15, 0x0A],
        'x' => [0, 0, 0x11, 0x0A, 0x04, 0x0A, 0x11],
        'y' => [0, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x0E],
        'z' => [0, 0, 0x1F, 0x02, 0x04, 0x08, 0x1F],
        ' ' => [0; 7],
        '.' => [0, 0, 0, 0, 0, 0x0C, 0x0C],
        ',' => [0, 0, 0, 0, 0x0C, 0x04, 0x08],
        ':' => [0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0],
        '-' => [0, 0, 0, 0x1F, 0, 0, 0],
        '+' => [0, 0x04, 0x04, 0x1F, 0x04, 0x04, 0],
        '=' => [0, 0, 0x1F, 0, 0x1F, 0, 0],
        '_' => [0, 0, 0, 0, 0, 0, 0x1F],
        '/' => [0, 0x01, 0x02, 0x04, 0x08, 0x10, 0],
        '|' => [0x04; 7],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '[' => [0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E],
        ']' => [0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E],
        _ => [0x0E, 0x11, 0x01, 0x02, 0x04, 0, 0x04],
    }
}

/// Horizontal advance of one character at `scale`, pixels.
pub fn advance(scale: u32) -> u32 {
    6 * scale
}

/// Height of a line of text at `scale`, pixels.
pub fn line_height(scale: u32) -> u32 {
    7 * scale
}

/// Width of `text` at `scale`.
pub fn text_width(text: &str, scale: u32) -> u32 {
    (text.chars().count() as u32 * advance(scale)).saturating_sub(scale)
}

/// Draws `text` with its top-left at `(x, y)`; pixels outside the image are skipped.
pub fn draw_text(img: &mut RgbImage, x: i64, y: i64, text: &str, scale: u32, color: [u8; 3]) {
    let s = scale.max(1) as i64;
    for (i, c) in text.chars().enumerate() {
        let gx = x + i as i64 * 6 * s;
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) == 0 {
                    continue;
                }
                for dy in 0..s {
                    for dx in 0..s {
                        put_pixel_clipped(img, gx + col * s + dx, y + row as i64 * s + dy, color);
                    }
                }
            }
        }
    }
}

/// Draws `text` turned a quarter turn anticlockwise (read bottom to top, as a y-axis title),
/// inside the box with top-left `(x, y)`, [`line_height`] wide and [`text_width`] tall; pixels
/// outside the image are skipped.
pub fn draw_text_up(img: &mut RgbImage, x: i64, y: i64, text: &str, scale: u32, color: [u8; 3]) {
    let s = scale.max(1);
    let (w, h) = (text_width(text, s), line_height(s));
    if w == 0 {
        return;
    }
    let mut flat = RgbImage::new(w, h);
    draw_text(&mut flat, 0, 0, text, s, [255, 255, 255]);
    for (u, v, p) in flat.enumerate_pixels() {
        if p.0[0] != 0 {
            put_pixel_clipped(img, x + v as i64, y + (w - 1 - u) as i64, color);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glyphs_are_distinct_and_drawn_where_asked() {
        let chars = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz.,:-+=_/|()[]";
        let glyphs: Vec<[u8; 7]> = chars.chars().map(glyph).collect();
        let unknown = glyph('\u{3b4}');
        for (i, a) in glyphs.iter().enumerate() {
            let c = chars.chars().nth(i);
            assert!(a.iter().all(|&r| r < 32), "{c:?} has a row wider than 5");
            // Every listed character has its own glyph, not the fallback.
            assert_ne!(*a, unknown, "{c:?} has no glyph");
            for (j, b) in glyphs.iter().enumerate().skip(i + 1) {
                assert_ne!(a, b, "{c:?} and {:?} look the same", chars.chars().nth(j));
            }
        }
        let mut img = RgbImage::new(20, 10);
        draw_text(&mut img, 1, 1, "1", 1, [255, 255, 255]);
        // '1' has its stem in column 2: pixel (1+2, 1+1) is set, (1, 1) is not.
        assert_eq!(img.get_pixel(3, 2).0, [255, 255, 255]);
        assert_eq!(img.get_pixel(1, 1).0, [0, 0, 0]);
        assert_eq!(text_width("ab", 2), 22);
        // Drawing off the image does not panic.
        draw_text(&mut img, -50, -50, "XYZ", 3, [1, 2, 3]);
        draw_text(&mut img, 15, 5, "WWW", 3, [1, 2, 3]);
    }

    #[test]
    fn lower_case_labels_are_not_drawn_upper_case() {
        let render = |text: &str| {
            let mut img = RgbImage::new(text_width(text, 1), line_height(1));
            draw_text(&mut img, 0, 0, text, 1, [255, 255, 255]);
            img
        };
        assert_ne!(render("mm"), render("MM"));
        assert_ne!(render("0.50 m"), render("0.50 M"));
        assert_ne!(render("val MAE (mm)"), render("VAL MAE (MM)"));
        // 'm' is three strokes on the x-height: its top two rows are empty, M's are not.
        let m = render("m");
        assert!((0..5).all(|x| m.get_pixel(x, 0).0 == [0, 0, 0] && m.get_pixel(x, 1).0 == [0, 0, 0]));
        assert_eq!(m.get_pixel(0, 2).0, [255, 255, 255]);
        assert_eq!(render("M").get_pixel(0, 0).0, [255, 255, 255]);
    }

    #[test]
    fn text_turned_up_is_the_flat_text_rotated_anticlockwise() {
        let (text, s) = ("Loss 1", 2);
        let (w, h) = (text_width(text, s), line_height(s));
        let mut flat = RgbImage::new(w, h);
        draw_text(&mut flat, 0, 0, text, s, [255, 255, 255]);
        let mut up = RgbImage::new(h + 3, w + 5);
        draw_text_up(&mut up, 3, 5, text, s, [255, 255, 255]);
        let on = |img: &RgbImage| img.pixels().filter(|p| p.0[0] != 0).count();
        assert!(on(&flat) > 50);
        assert_eq!(on(&up), on(&flat));
        // The flat text's left end (its first letter) lands at the bottom, its top edge at the left.
        for (u, v, p) in flat.enumerate_pixels() {
            assert_eq!(up.get_pixel(3 + v, 5 + w - 1 - u), p, "flat ({u}, {v})");
        }
        draw_text_up(&mut up, -40, -40, "WWW", 3, [1, 2, 3]);
    }
}
