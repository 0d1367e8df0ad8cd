//! `prepare_void` with `undistort`: frames come out cropped with K shifted, a straight 3D edge that
//! the lens bends comes out straight (in the image and as a line feature), and a resume never
//! mixes the undistorted and the raw preparation.

mod common;

use std::path::Path;

use glam::DMat4;
use structmdc_features::{
    read_depth_png, read_features_json, read_intrinsics, read_rgb, DepthMap, Distortion, Intrinsics, Mask, Pose, RgbImage, Split,
    VoidSampleData, VoidWriter,
};
use structmdc_prepare::{prepare_void, PrepareReport, Undistort};

const W: u32 = 320;
const H: u32 = 240;
const MARGIN: u32 = 8;

fn lens() -> Distortion {
    Distortion::new(-0.25, 0.06, 0.001, -0.0008, 0.0)
}

fn k() -> Intrinsics {
    Intrinsics::VOID.scaled(0.5, 0.5)
}

/// The straight edge, in pinhole pixels of `k()`: `x = 40 + 0.05 y` (dark left of it, bright right).
fn edge_x(y: f64) -> f64 {
    40.0 + 0.05 * y
}

/// What the lens shows of a fronto-parallel wall at 2 m carrying the edge: each pixel's 4x4
/// subsamples bent back to their pinhole position and shaded by the side of the edge they fall on.
fn distorted_edge_frame() -> (RgbImage, DepthMap) {
    let (k, d) = (k(), lens());
    let mut img = RgbImage::new(W, H);
    for (x, y, p) in img.enumerate_pixels_mut() {
        let mut bright = 0.0;
        for sy in 0..4 {
            for sx in 0..4 {
                let (u, v) = (f64::from(x) - 0.375 + 0.25 * f64::from(sx), f64::from(y) - 0.375 + 0.25 * f64::from(sy));
                let (pu, pv) = d.undistort_pixel(&k, u, v).expect("the lens does not fold in the frame");
                bright += if pu > edge_x(pv) { 1.0 / 16.0 } else { 0.0 };
            }
        }
        let g = (40.0 + 180.0 * bright + 0.5) as u8;
        p.0 = [g, g, g];
    }
    (img, DepthMap::from_vec(W, H, vec![2.0; (W * H) as usize]))
}

/// A one-sequence VOID-like tree of three copies of the distorted frame.
fn raw_void(root: &Path) {
    let (img, gt) = distorted_edge_frame();
    let sparse = DepthMap::zeros(W, H);
    let validity = Mask::empty(W, H);
    let pose = Pose::new(DMat4::IDENTITY);
    let mut wr = VoidWriter::new(root, 150).unwrap();
    for i in 0..3 {
        let data = VoidSampleData {
            image: &img,
            sparse_depth: &sparse,
            validity_map: &validity,
            ground_truth: &gt,
            intrinsics: &k(),
            pose: &pose,
        };
        for split in [Split::Train, Split::Test] {
            wr.write_sample(split, "edge", &format!("1552000000.{i:04}"), &data).unwrap();
        }
    }
    wr.finish().unwrap();
}

/// Per row of `img` away from the top and bottom, the sub-pixel column where the brightness crosses
/// halfway (the first crossing from the left).
fn crossings(img: &RgbImage) -> Vec<(f64, f64)> {
    let mid = (40.0 + 220.0) / 2.0;
    let mut out = Vec::new();
    for y in 4..img.height() - 4 {
        let g = |x: u32| f64::from(img.get_pixel(x, y).0[0]);
        if let Some(x) = (0..img.width() - 1).find(|&x| g(x) < mid && g(x + 1) >= mid) {
            out.push((f64::from(x) + (mid - g(x)) / (g(x + 1) - g(x)), f64::from(y)));
        }
    }
    out
}

/// Largest distance of the points from their least-squares line `x = a + b y`.
fn straightness(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (my, mx) = (pts.iter().map(|p| p.1).sum::<f64>() / n, pts.iter().map(|p| p.0).sum::<f64>() / n);
    let b = pts.iter().map(|p| (p.1 - my) * (p.0 - mx)).sum::<f64>() / pts.iter().map(|p| (p.1 - my).powi(2)).sum::<f64>();
    pts.iter().map(|p| (p.0 - mx - b * (p.1 - my)).abs()).fold(0.0, f64::max) / (1.0 + b * b).sqrt()
}

#[test]
fn undistorted_frames_are_cropped_straight_and_their_k_shifted() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("release");
    raw_void(&root);
    let (raw, _) = distorted_edge_frame();
    let bent = straightness(&crossings(&raw));
    assert!(bent > 2.0, "the lens should bend the edge by pixels, bends it {bent}");

    let out = dir.path().join("prepared");
    let mut cfg = common::void_cfg(&root, &out, 1);
    cfg.undistort = Some(Undistort { distortion: lens(), crop_margin: MARGIN });
    let report = prepare_void(&cfg).unwrap();
    assert_eq!((report.prepared, report.failed), (3, 0), "{}", report.summary());

    let frame = |kind: &str, ext: &str| out.join("edge").join(kind).join(format!("1552000000.0000.{ext}"));
    let img = read_rgb(frame("image", "png")).unwrap();
    let (ow, oh) = (W - 2 * MARGIN, H - 2 * MARGIN);
    assert_eq!(img.dimensions(), (ow, oh));
    let gt = read_depth_png(frame("ground_truth", "png")).unwrap();
    assert_eq!((gt.width, gt.height), (ow, oh));
    // Barrel distortion: the pinhole frame lies inside what the lens saw, so no hole.
    assert!(gt.data.iter().all(|&z| z == 2.0));
    let kk = read_intrinsics(out.join("edge").join("K.txt")).unwrap();
    let want = Intrinsics { cx: k().cx - f64::from(MARGIN), cy: k().cy - f64::from(MARGIN), ..k() };
    assert!((kk.fx - want.fx).abs() < 1e-9 && (kk.cx - want.cx).abs() < 1e-9 && (kk.cy - want.cy).abs() < 1e-9, "{kk:?}");

    // The edge is straight again, where it should be.
    let pts = crossings(&img);
    assert!(pts.len() > 150);
    assert!(straightness(&pts) < 0.3, "undistorted edge bends by {}", straightness(&pts));
    let m = f64::from(MARGIN);
    for &(x, y) in &pts {
        assert!((x - (edge_x(y + m) - m)).abs() < 0.3, "edge at ({x}, {y}), expected x {}", edge_x(y + m) - m);
    }
    // And a line feature follows it: both ends within a pixel of the true edge, most of it covered.
    let ff = read_features_json(frame("features", "json")).unwrap();
    assert_eq!((ff.width, ff.height), (ow, oh));
    assert_eq!(ff.intrinsics, kk);
    let on_edge = |x: f64, y: f64| (x - (edge_x(y + m) - m)).abs() < 1.0;
    let best = ff.lines.iter().filter(|l| on_edge(l.x_s, l.y_s) && on_edge(l.x_e, l.y_e)).map(|l| l.length()).fold(0.0, f64::max);
    assert!(best > 0.8 * f64::from(oh), "longest line on the edge {best} px of {oh}: {:?}", ff.lines);

    // The settings are part of the configuration hash: the raw preparation into the same folder
    // redoes every frame, the same one again skips them all.
    let manifest: PrepareReport = serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest.config["undistort"]["crop_margin"], MARGIN);
    assert_eq!(manifest.config["undistort"]["distortion"]["k1"], -0.25);
    let again = prepare_void(&cfg).unwrap();
    assert_eq!((again.skipped, again.prepared), (3, 0));
    let mut raw_cfg = cfg.clone();
    raw_cfg.undistort = None;
    let raw_run = prepare_void(&raw_cfg).unwrap();
    assert_ne!(raw_run.config_hash, report.config_hash);
    assert_eq!((raw_run.skipped, raw_run.prepared), (0, 3));
    assert_eq!(read_rgb(frame("image", "png")).unwrap().dimensions(), (W, H));
    assert!(raw_run.config.get("undistort").is_none(), "no undistort key without undistortion");
    let mut other = cfg.clone();
    other.undistort = Some(Undistort { distortion: lens(), crop_margin: MARGIN + 1 });
    assert_eq!(prepare_void(&other).unwrap().prepared, 3);

    // A margin that leaves nothing stops the run up front.
    let mut bad = cfg.clone();
    bad.undistort = Some(Undistort { distortion: lens(), crop_margin: H / 2 });
    assert!(prepare_void(&bad).is_err());
}
