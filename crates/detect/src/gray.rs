//! RGB to gray conversion.

use image::RgbImage;

/// Luma in [0, 255] with the BT.601 weights of OpenCV's `cvtColor(RGB2GRAY)`, row-major, unrounded
/// (both detectors work on floats; rounding to 8 bits would only add quantisation noise).
pub fn luma(rgb: &RgbImage) -> Vec<f32> {
    rgb.pixels().map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).collect()
}
