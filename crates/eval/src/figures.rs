//! Figures: a grid PNG per chosen frame (the image with its point and line features, the mesh over
//! the image, the mesh depth, each model's prediction, the ground truth, the best model's absolute
//! error; one colour map and one scale for every depth tile with a colour bar, the error with its
//! own map and bar) and coloured point clouds (`.ply`) of the predictions.

use std::io::Write;
use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use structmdc_features::{atomic_write, DepthMap, FrameFeatures, Intrinsics};
use structmdc_mesh::{classify_point, prepare_line, Mesh, MeshConfig};
use structmdc_raster::draw_preview;
use structmdc_synth::{colormap_depth, contact_sheet, draw_lines, turbo};

use crate::config::PlyFormat;
use crate::error::{EvalError, Result};
use crate::font::{draw_text, line_height, text_width};
use crate::report::{FigureReport, PointCloudFile};

const POINT: [u8; 3] = [0, 255, 0];
const LINE: [u8; 3] = [255, 0, 0];
const NO_DATA: [u8; 3] = [48, 48, 48];
const TITLE_BG: [u8; 3] = [24, 24, 24];
const TEXT: [u8; 3] = [235, 235, 235];

/// Black -> red -> yellow -> white ("hot"), `t` in [0, 1]: the error map, distinct from the depth map.
pub fn hot(t: f32) -> [u8; 3] {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 1.0 };
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [q(3.0 * t), q(3.0 * t - 1.0), q(3.0 * t - 2.0)]
}

/// The `p`-quantile (0..1) of `values` (sorted in place; empty: `None`).
fn quantile(values: &mut [f32], p: f64) -> Option<f32> {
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

/// The image with the features the mesh accepts: lines in red, points as green 3x3 dots.
pub fn draw_features(image: &RgbImage, features: &FrameFeatures) -> RgbImage {
    let mut out = image.clone();
    let (w, h) = image.dimensions();
    let cfg = MeshConfig::default();
    let lines: Vec<_> =
        features.lines.iter().filter_map(|l| prepare_line(l, features.width, features.height, &cfg).ok().map(|(l, _)| l)).collect();
    draw_lines(&mut out, &lines, LINE);
    for p in features.points.iter().filter(|p| classify_point(p, features.width, features.height, &cfg).is_ok()) {
        let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (x, y) = (cx + dx, cy + dy);
                if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                    out.put_pixel(x as u32, y as u32, Rgb(POINT));
                }
            }
        }
    }
    out
}

fn text_scale(tile_width: u32) -> u32 {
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
/// the top, middle and bottom with the value and `unit`, with `title` in a strip above it.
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

/// Back-projects every pixel with a finite positive depth through `k` and writes the points with
/// the image's colour as a PLY (`x y z` float metres in the camera frame, `red green blue` uchar).
/// Returns the vertex count.
pub fn write_ply(path: &Path, depth: &DepthMap, image: &RgbImage, k: &Intrinsics, format: PlyFormat) -> Result<usize> {
    if image.dimensions() != (depth.width, depth.height) {
        return Err(EvalError::data(
            path,
            format!("image is {:?}, the depth {}x{}", image.dimensions(), depth.width, depth.height),
        ));
    }
    let mut vertices = Vec::new();
    for y in 0..depth.height {
        for x in 0..depth.width {
            let z = depth.get(x, y);
            if z.is_finite() && z > 0.0 {
                let p = k.back_project(x as f64, y as f64, z as f64);
                vertices.push(([p.x as f32, p.y as f32, p.z as f32], image.get_pixel(x, y).0));
            }
        }
    }
    let n = vertices.len();
    let fmt = match format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::BinaryLittleEndian => "binary_little_endian",
    };
    atomic_write(path, |w| {
        write!(
            w,
            "ply\nformat {fmt} 1.0\ncomment structmdc prediction back-projected with K\nelement vertex {n}\n\
             property float x\nproperty float y\nproperty float z\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
        )?;
        for (p, c) in &vertices {
            match format {
                PlyFormat::Ascii => writeln!(w, "{} {} {} {} {} {}", p[0], p[1], p[2], c[0], c[1], c[2])?,
                PlyFormat::BinaryLittleEndian => {
                    for v in p {
                        w.write_all(&v.to_le_bytes())?;
                    }
                    w.write_all(c)?;
                }
            }
        }
        Ok(())
    })?;
    Ok(n)
}

/// Reads a PLY written by [`write_ply`] (either encoding): the vertices and colours.
pub fn read_ply(path: &Path) -> Result<Vec<([f32; 3], [u8; 3])>> {
    let bytes = std::fs::read(path).map_err(|e| EvalError::io(path, e))?;
    let bad = |m: String| EvalError::data(path, m);
    let end = b"end_header\n";
    let at = bytes.windows(end.len()).position(|w| w == end).ok_or_else(|| bad("no end_header".into()))?;
    let header = std::str::from_utf8(&bytes[..at]).map_err(|_| bad("header is not UTF-8".into()))?;
    let body = &bytes[at + end.len()..];
    let mut lines = header.lines();
    if lines.next() != Some("ply") {
        return Err(bad("not a PLY file".into()));
    }
    let (mut format, mut n) = (None, None);
    let mut props = Vec::new();
    for l in lines {
        let t: Vec<&str> = l.split_whitespace().collect();
        match t.as_slice() {
            ["format", f, "1.0"] => format = Some(f.to_string()),
            ["element", "vertex", c] => n = c.parse::<usize>().ok(),
            ["property", ty, name] => props.push(format!("{ty} {name}")),
            _ => {}
        }
    }
    let expected = ["float x", "float y", "float z", "uchar red", "uchar green", "uchar blue"];
    if props != expected {
        return Err(bad(format!("vertex properties {props:?}, expected {expected:?}")));
    }
    let n = n.ok_or_else(|| bad("no vertex count".into()))?;
    let mut out = Vec::with_capacity(n);
    match format.as_deref() {
        Some("binary_little_endian") => {
            if body.len() != 15 * n {
                return Err(bad(format!("{} body bytes for {n} vertices (15 each)", body.len())));
            }
            for v in body.chunks_exact(15) {
                let f = |i: usize| f32::from_le_bytes([v[i], v[i + 1], v[i + 2], v[i + 3]]);
                out.push(([f(0), f(4), f(8)], [v[12], v[13], v[14]]));
            }
        }
        Some("ascii") => {
            let text = std::str::from_utf8(body).map_err(|_| bad("body is not UTF-8".into()))?;
            for (i, l) in text.lines().enumerate() {
                let t: Vec<&str> = l.split_whitespace().collect();
                let parse_err = || bad(format!("vertex {i}: {l:?}"));
                if t.len() != 6 {
                    return Err(parse_err());
                }
                let f = |j: usize| t[j].parse::<f32>().map_err(|_| parse_err());
                let u = |j: usize| t[j].parse::<u8>().map_err(|_| parse_err());
                out.push(([f(0)?, f(1)?, f(2)?], [u(3)?, u(4)?, u(5)?]));
            }
            if out.len() != n {
                return Err(bad(format!("{} vertices, the header says {n}", out.len())));
            }
        }
        other => return Err(bad(format!("unsupported format {other:?}"))),
    }
    Ok(out)
}

/// What one frame's figure shows.
pub struct FigureInputs<'a> {
    /// `<seq>/<ts>`.
    pub frame: &'a str,
    pub image: &'a RgbImage,
    pub features: &'a FrameFeatures,
    pub intrinsics: Intrinsics,
    /// The structural sketch (CDT) and its mesh depth.
    pub mesh: &'a Mesh,
    pub mesh_depth: &'a DepthMap,
    pub ground_truth: &'a DepthMap,
    /// Each model's prediction, labelled, in table order.
    pub predictions: &'a [(String, DepthMap)],
    /// Index into `predictions` of the model whose error is shown.
    pub best: Option<usize>,
    pub min_depth: f64,
    pub max_depth: f64,
}

/// File-name form of a label: lower-case alphanumerics, `+` dropped, other runs become one `-`.
pub fn slug(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if c == '+' {
            // "P+L+M" -> "plm".
        } else if !out.ends_with('-') && !out.is_empty() {
            out.push('-');
        }
    }
    while out.ends_with('-') {
        out.pop();
    }
    if out.is_empty() {
        out.push('x');
    }
    out
}

/// Writes `<dir>/<frame-slug>.png` (the grid) and `<dir>/<frame-slug>/<method-slug>.ply` per model.
pub fn write_figure(dir: &Path, f: &FigureInputs, ply: PlyFormat) -> Result<FigureReport> {
    let (w, h) = f.image.dimensions();
    for (what, d) in [("mesh depth", f.mesh_depth), ("ground truth", f.ground_truth)]
        .into_iter()
        .chain(f.predictions.iter().map(|(n, d)| (n.as_str(), d)))
    {
        if (d.width, d.height) != (w, h) {
            return Err(EvalError::data(dir, format!("{}: {what} is {}x{}, the image {w}x{h}", f.frame, d.width, d.height)));
        }
    }
    let [lo, hi] = depth_scale(f.ground_truth, f.min_depth, f.max_depth);
    let depth_tile = |d: &DepthMap| colormap_depth(d, lo, hi);
    let mut tiles = Vec::new();
    let mut row1 = Vec::new();
    let mut add = |row: &mut Vec<RgbImage>, img: RgbImage, title: String| {
        row.push(titled(&img, &title));
        tiles.push(title);
    };
    add(&mut row1, draw_features(f.image, f.features), "image, points, lines".into());
    add(&mut row1, draw_preview(f.image, f.mesh, f.features), "mesh".into());
    add(&mut row1, depth_tile(f.mesh_depth), "mesh depth".into());
    add(&mut row1, depth_tile(f.ground_truth), "ground truth".into());
    let mut row2 = Vec::new();
    for (name, d) in f.predictions {
        add(&mut row2, depth_tile(d), name.clone());
    }
    let mut error_range = [0.0, 0.0];
    let mut best_method = None;
    if let Some((name, d)) = f.best.and_then(|i| f.predictions.get(i)) {
        let err = abs_error(d, f.ground_truth, f.min_depth, f.max_depth);
        let mut e: Vec<f32> = err.iter().flatten().copied().collect();
        let high = quantile(&mut e, 0.99).unwrap_or(0.0).max(0.01);
        error_range = [0.0, high];
        add(&mut row2, colormap_error(&err, w, h, high), format!("abs error, {name}"));
        best_method = Some(name.clone());
    }
    row1.push(colour_bar(turbo, lo, hi, "m", h, w, "depth"));
    tiles.push("depth colour bar".into());
    if best_method.is_some() {
        row2.push(colour_bar(hot, error_range[0], error_range[1], "m", h, w, "error"));
        tiles.push("error colour bar".into());
    }
    let rows: Vec<Vec<RgbImage>> = [row1, row2].into_iter().filter(|r| !r.is_empty()).collect();
    let sheet = contact_sheet(&rows);
    let stem = slug(f.frame);
    let grid = dir.join(format!("{stem}.png"));
    let mut png = Vec::new();
    sheet
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| EvalError::data(&grid, format!("PNG encoding: {e}")))?;
    structmdc_features::atomic_write_bytes(&grid, &png)?;
    let mut point_clouds = Vec::new();
    for (name, d) in f.predictions {
        let path: PathBuf = dir.join(&stem).join(format!("{}.ply", slug(name)));
        let vertices = write_ply(&path, d, f.image, &f.intrinsics, ply)?;
        point_clouds.push(PointCloudFile { method: name.clone(), path, vertices });
    }
    Ok(FigureReport {
        frame: f.frame.to_string(),
        grid,
        tiles,
        depth_range: [lo, hi],
        error_range,
        best_method,
        point_clouds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert_eq!(slug("P+L+M+R (Struct-MDC) [run/step-3]"), "plmr-struct-mdc-run-step-3");
        assert_eq!(slug("seq_01/1552.25"), "seq-01-1552-25");
        assert_eq!(slug("***"), "x");
    }

    #[test]
    fn ply_round_trips_in_both_encodings() {
        let dir = tempfile::tempdir().unwrap();
        let k = Intrinsics { fx: 10.0, fy: 20.0, cx: 1.0, cy: 0.5 };
        let d = DepthMap::from_vec(3, 2, vec![2.0, 0.0, 1.0, f32::NAN, 4.0, -1.0]);
        let img = RgbImage::from_fn(3, 2, |x, y| Rgb([x as u8 * 10, y as u8 * 100, 7]));
        for fmt in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian] {
            let path = dir.path().join(format!("{fmt:?}.ply"));
            assert_eq!(write_ply(&path, &d, &img, &k, fmt).unwrap(), 3);
            let v = read_ply(&path).unwrap();
            assert_eq!(v.len(), 3);
            // Pixel (0,0) at 2 m: x = (0-1)/10*2, y = (0-0.5)/20*2.
            assert_eq!(v[0].0, [-0.2, -0.05, 2.0]);
            assert_eq!(v[0].1, [0, 0, 7]);
            // Pixel (1,1) at 4 m: x = 0, y = 0.5/20*4 = 0.1.
            assert_eq!(v[2].0, [0.0, 0.1, 4.0]);
            assert_eq!(v[2].1, [10, 100, 7]);
        }
        let bad = DepthMap::zeros(2, 2);
        assert!(write_ply(&dir.path().join("bad.ply"), &bad, &img, &k, PlyFormat::Ascii).is_err());
        std::fs::write(dir.path().join("trunc.ply"), b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\nabc").unwrap();
        assert!(read_ply(&dir.path().join("trunc.ply")).is_err());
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
