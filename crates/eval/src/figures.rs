//! Figures: a grid PNG per chosen frame (the image with its point and line features, the mesh over
//! the image, the mesh depth, each model's prediction, the ground truth, the best model's absolute
//! error; one colour map and one scale for every depth tile with a colour bar, the error with its
//! own map and bar) and coloured point clouds (`.ply`) of the predictions.

use std::io::Write;
use std::path::{Path, PathBuf};

use image::RgbImage;
use structmdc_features::{atomic_write, DepthMap, FrameFeatures, Intrinsics};
use structmdc_mesh::{classify_point, prepare_line, Mesh, MeshConfig};
use structmdc_raster::draw_preview;
use structmdc_viz::{
    abs_error, colormap_depth, colormap_error, colour_bar, contact_sheet, depth_scale, draw_features, hot, quantile, titled, turbo,
};

use crate::config::PlyFormat;
use crate::error::{EvalError, Result};
use crate::report::{FigureReport, PointCloudFile};

/// The image with the features the mesh accepts (points, and lines clipped by the mesh's own
/// rules) drawn over it.
fn features_tile(image: &RgbImage, features: &FrameFeatures) -> RgbImage {
    let cfg = MeshConfig::default();
    let (w, h) = (features.width, features.height);
    let lines: Vec<_> = features.lines.iter().filter_map(|l| prepare_line(l, w, h, &cfg).ok().map(|(l, _)| l)).collect();
    let points: Vec<_> = features.points.iter().filter(|p| classify_point(p, w, h, &cfg).is_ok()).cloned().collect();
    draw_features(image, &points, &lines)
}

/// Back-projects every pixel with a finite positive depth through `k` and writes the points with
/// the image's colour as a PLY (`x y z` float metres in the camera frame, `red green blue` uchar).
/// Returns the vertex count.
pub fn write_ply(path: &Path, depth: &DepthMap, image: &RgbImage, k: &Intrinsics, format: PlyFormat) -> Result<usize> {
    if image.dimensions() != (depth.width, depth.height) {
        return Err(EvalError::data(path, format!("image is {:?}, the depth {}x{}", image.dimensions(), depth.width, depth.height)));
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
    add(&mut row1, features_tile(f.image, f.features), "image, points, lines".into());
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
    Ok(FigureReport { frame: f.frame.to_string(), grid, tiles, depth_range: [lo, hi], error_range, best_method, point_clouds })
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    #[test]
    fn slugs() {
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
}
