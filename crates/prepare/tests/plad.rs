//! A small fake PLAD tree (planar scenes, a grid of SLAM points, its triangles as `mesh_uv`):
//! prepare_plad rebuilds the authors' mesh from the CSV with depth looked up in the sparse depth,
//! and on a plane the mesh depth is the ground truth.

use std::io::Write;
use std::path::Path;

use structmdc_features::{
    apply_budget, read_depth_png, read_features_json, read_intrinsics, read_validity_png, write_depth_png, write_rgb, write_validity_png,
    DepthMap, FeatureBudget, Intrinsics, Mask, RgbImage,
};
use structmdc_prepare::{prepare_plad, PreparePladConfig, RunOptions, PLAD_SIZE};

const W: u32 = 96;
const H: u32 = 54;
const STEP: u32 = 16;

/// A plane: inverse depth affine in the pixel coordinates.
fn plane(x: f64, y: f64, tilt: f64) -> f64 {
    1.0 / (0.4 + 0.002 * x + tilt * y)
}

fn write_frame(seq: &Path, ts: &str, tilt: f64) {
    let mut gt = DepthMap::zeros(W, H);
    for y in 0..H {
        for x in 0..W {
            gt.set(x, y, plane(f64::from(x), f64::from(y), tilt) as f32);
        }
    }
    let grid: Vec<u32> = (0..W).step_by(STEP as usize).collect();
    let rows: Vec<u32> = (0..H).step_by(STEP as usize).collect();
    let mut sparse = DepthMap::zeros(W, H);
    let mut validity = Mask::empty(W, H);
    for &y in &rows {
        for &x in &grid {
            sparse.set(x, y, gt.get(x, y));
            validity.set(x, y, true);
        }
    }
    // A stray depth without validity must be ignored.
    sparse.set(1, 1, 9.0);
    let img = RgbImage::from_fn(W, H, |x, y| image::Rgb([(x * 7 % 256) as u8, (y * 11 % 256) as u8, ((x + y) % 256) as u8]));
    let mut csv = write_release_frame(seq, ts, &img, &gt, &sparse, &validity);
    for r in rows.windows(2) {
        for c in grid.windows(2) {
            let (x0, x1, y0, y1) = (c[0], c[1], r[0], r[1]);
            for (x, y) in [(x0, y0), (x1, y0), (x1, y1), (x0, y0), (x1, y1), (x0, y1)] {
                writeln!(csv, "{x},{y}").unwrap();
            }
        }
    }
}

/// Writes one frame of a PLAD release (image, ground truth, sparse depth, validity) and returns its
/// `mesh_uv` CSV, open for the triangles.
fn write_release_frame(seq: &Path, ts: &str, img: &RgbImage, gt: &DepthMap, sparse: &DepthMap, validity: &Mask) -> std::fs::File {
    write_rgb(seq.join("image").join(format!("{ts}.png")), img).unwrap();
    write_depth_png(seq.join("ground_truth").join(format!("{ts}.png")), gt).unwrap();
    write_depth_png(seq.join("sparse_depth").join(format!("{ts}.png")), sparse).unwrap();
    write_validity_png(seq.join("validity_map").join(format!("{ts}.png")), validity).unwrap();
    std::fs::create_dir_all(seq.join("mesh_uv")).unwrap();
    std::fs::File::create(seq.join("mesh_uv").join(format!("{ts}.csv"))).unwrap()
}

#[test]
fn fake_plad_tree_prepares_with_the_authors_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("plad");
    for (seq, tilt) in [("corridor_3", 0.004), ("lab_1", 0.001)] {
        for ts in ["000000", "000001", "000002"] {
            write_frame(&root.join(seq), ts, tilt);
        }
    }
    // A bad frame: its mesh_uv file is missing.
    write_frame(&root.join("lab_1"), "000003", 0.001);
    std::fs::remove_file(root.join("lab_1/mesh_uv/000003.csv")).unwrap();

    let out = dir.path().join("prepared");
    let cfg = PreparePladConfig {
        root: root.clone(),
        out: out.clone(),
        // The default is 5 (the authors' offset_idx); these sequences are 3 and 4 frames long.
        offset: 1,
        run: RunOptions { progress: false, ..RunOptions::default() },
        ..PreparePladConfig::default()
    };
    let report = prepare_plad(&cfg).unwrap();
    assert_eq!((report.prepared, report.failed), (6, 1), "{}", report.summary());
    assert_eq!(report.failures[0].file, root.join("lab_1/mesh_uv/000003.csv"));
    assert_eq!((report.train_frames, report.test_frames), (4, 3));
    assert!(report.release_mesh, "the manifest tells training that mesh_depth/ is the authors' mesh");
    // lab_1 has 4 frames, offset 1: triplets (0,1,2) and (1,2,3), the second uses the failed frame.
    assert_eq!(std::fs::read_to_string(out.join("train_triplets.txt")).unwrap(), "lab_1/000000 lab_1/000001 lab_1/000002\n");
    assert_eq!(std::fs::read_to_string(out.join("test_frames.txt")).unwrap(), "corridor_3/000000\ncorridor_3/000001\ncorridor_3/000002\n");

    let k = read_intrinsics(out.join("corridor_3/K.txt")).unwrap();
    let want = Intrinsics::PLAD.scaled(f64::from(W) / f64::from(PLAD_SIZE[0]), f64::from(H) / f64::from(PLAD_SIZE[1]));
    assert!((k.fx - want.fx).abs() < 1e-6 && (k.cy - want.cy).abs() < 1e-6, "{k:?} vs {want:?}");

    let f = |kind: &str, ext: &str| out.join("corridor_3").join(kind).join(format!("000001.{ext}"));
    let ff = read_features_json(f("features", "json")).unwrap();
    assert_eq!(ff.points.len(), 6 * 4, "the SLAM points at valid pixels only");
    assert!(ff.lines.is_empty());
    let gt = read_depth_png(f("ground_truth", "png")).unwrap();
    let md = read_depth_png(f("mesh_depth", "png")).unwrap();
    let mask = read_validity_png(f("mesh_mask", "png")).unwrap();
    // The grid spans x 0..=80, y 0..=48: the mesh covers that rectangle (its right and bottom
    // edges depend on the fill rule) and nothing outside it.
    assert!((80 * 48..=81 * 49).contains(&mask.count()), "{}", mask.count());
    assert!((0..H).all(|y| (81..W).all(|x| !mask.get(x, y))));
    let mut worst = 0.0f32;
    for y in 0..H {
        for x in 0..W {
            if mask.get(x, y) {
                worst = worst.max((md.get(x, y) - gt.get(x, y)).abs());
            }
        }
    }
    // Plane fill is exact on a plane; what is left is the 1/256 m quantisation of the PNGs.
    assert!(worst <= 2.0 / 256.0, "mesh depth off the plane by {worst} m");
    assert_eq!(report.features.points, 6 * 24);
}

/// The authors' setup scripts use `offset_idx = 5`: triplets `(t-5, t, t+5)` by default for PLAD,
/// NYUv2 and VOID alike.
#[test]
fn default_triplets_are_five_frames_apart() {
    assert_eq!(PreparePladConfig::default().offset, 5);
    assert_eq!(structmdc_prepare::PrepareNyuConfig::default().offset, 5);
    assert_eq!(structmdc_prepare::PrepareVoidConfig::default().offset, 5);
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("plad");
    for i in 0..12 {
        write_frame(&root.join("lab_1"), &format!("{i:06}"), 0.001);
    }
    write_frame(&root.join("corridor_3"), "000000", 0.004);
    let out = dir.path().join("prepared");
    let cfg = PreparePladConfig {
        root,
        out: out.clone(),
        run: RunOptions { progress: false, ..RunOptions::default() },
        ..PreparePladConfig::default()
    };
    let report = prepare_plad(&cfg).unwrap();
    assert_eq!((report.prepared, report.failed, report.train_triplets), (13, 0, 2), "{}", report.summary());
    assert_eq!(
        std::fs::read_to_string(out.join("train_triplets.txt")).unwrap(),
        "lab_1/000000 lab_1/000005 lab_1/000010\nlab_1/000001 lab_1/000006 lab_1/000011\n"
    );
    // Unconstrained by default: every SLAM point is stored.
    let ff = read_features_json(out.join("lab_1/features/000003.json")).unwrap();
    assert_eq!(ff.points.len(), 6 * 4);
    assert!(report.budget.max_features.is_none());
}

/// Pixels of the 8-connected digital segment from `a` to `b` (Bresenham).
fn run(a: (i64, i64), b: (i64, i64)) -> Vec<(u32, u32)> {
    let (mut x, mut y) = a;
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
    let mut err = dx + dy;
    let mut out = vec![(x as u32, y as u32)];
    while (x, y) != b {
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
        out.push((x as u32, y as u32));
    }
    out
}

/// Depth at pixel `p` of the image segment `a`-`b` whose ends lie at depths `za`, `zb` on a
/// straight 3D segment: perspective keeps inverse depth affine along the image segment.
fn segment_depth(a: (i64, i64), b: (i64, i64), za: f64, zb: f64, p: (u32, u32)) -> f32 {
    let (dx, dy) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
    let s = (((p.0 as f64 - a.0 as f64) * dx + (p.1 as f64 - a.1 as f64) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    (1.0 / ((1.0 - s) / za + s / zb)) as f32
}

const HORIZONTAL: ((i64, i64), (i64, i64), f64, f64) = ((20, 15), (120, 15), 2.0, 3.0);
const DIAGONAL: ((i64, i64), (i64, i64), f64, f64) = ((30, 40), (100, 90), 1.5, 4.0);
const ISOLATED: [(u32, u32); 5] = [(5, 5), (150, 5), (10, 60), (110, 60), (150, 112)];

/// A 160x120 PLAD frame whose sparse depth holds isolated SLAM points, two drawn lines (horizontal
/// and diagonal, perspective-correct depth), a curved run (an arc of radius 20) and a straight run
/// with a depth jump.
fn write_line_frame(seq: &Path, ts: &str) {
    let (w, h) = (160u32, 120u32);
    let mut sparse = DepthMap::zeros(w, h);
    let mut validity = Mask::empty(w, h);
    let mut put = |x: u32, y: u32, z: f32| {
        sparse.set(x, y, z);
        validity.set(x, y, true);
    };
    for &(x, y) in &ISOLATED {
        put(x, y, 2.5);
    }
    for (a, b, za, zb) in [HORIZONTAL, DIAGONAL] {
        for p in run(a, b) {
            put(p.0, p.1, segment_depth(a, b, za, zb, p));
        }
    }
    // An arc, upper half of a circle around (130, 80), at constant depth.
    for i in 0..=400 {
        let a = std::f64::consts::PI * f64::from(i) / 400.0;
        put((130.0 + 20.0 * a.cos()).round() as u32, (80.0 - 20.0 * a.sin()).round() as u32, 2.0);
    }
    // A straight run at y = 105 whose depth jumps from 2 m to 3 m halfway.
    for x in 20..=80u32 {
        put(x, 105, if x < 50 { 2.0 } else { 3.0 });
    }
    let gt = DepthMap::from_vec(w, h, vec![2.0; (w * h) as usize]);
    let img = RgbImage::from_fn(w, h, |x, y| image::Rgb([(x % 256) as u8, (y % 256) as u8, 0]));
    let mut csv = write_release_frame(seq, ts, &img, &gt, &sparse, &validity);
    for (x, y) in [(5, 5), (150, 5), (110, 60), (5, 5), (110, 60), (10, 60)] {
        writeln!(csv, "{x},{y}").unwrap();
    }
}

/// Prepares the one-frame release of `write_line_frame` with `budget`: (temp dir, prepared folder, features).
fn prepare_line_frame(budget: FeatureBudget) -> (tempfile::TempDir, std::path::PathBuf, structmdc_features::FrameFeatures) {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("plad");
    write_line_frame(&root.join("lab_1"), "000000");
    let out = dir.path().join("prepared");
    let cfg = PreparePladConfig {
        root,
        out: out.clone(),
        offset: 1,
        budget,
        run: RunOptions { progress: false, ..RunOptions::default() },
        ..PreparePladConfig::default()
    };
    let report = prepare_plad(&cfg).unwrap();
    assert_eq!((report.prepared, report.failed), (1, 0), "{}", report.summary());
    let ff = read_features_json(out.join("lab_1/features/000000.json")).unwrap();
    (dir, out, ff)
}

#[test]
fn drawn_line_runs_become_line_features() {
    let (_dir, out, ff) = prepare_line_frame(PreparePladConfig::default().budget);

    // The two drawn lines, longest first (horizontal 100 px, diagonal 86 px), endpoints within
    // 1 px and depths within 1% (either direction).
    let long: Vec<_> = ff.lines.iter().filter(|l| l.length() > 25.0).collect();
    assert_eq!(long.len(), 2, "{:?}", ff.lines);
    for (l, (a, b, za, zb)) in long.iter().zip([HORIZONTAL, DIAGONAL]) {
        let near =
            |x: f64, y: f64, z: f64, p: (i64, i64), zp: f64| (x - p.0 as f64).hypot(y - p.1 as f64) <= 1.0 && (z - zp).abs() <= 0.01 * zp;
        let fwd = near(l.x_s, l.y_s, l.z_s, a, za) && near(l.x_e, l.y_e, l.z_e, b, zb);
        let back = near(l.x_s, l.y_s, l.z_s, b, zb) && near(l.x_e, l.y_e, l.z_e, a, za);
        assert!(fwd || back, "{l:?} is not the line {a:?}-{b:?}");
    }
    assert!(ff.lines.windows(2).all(|w| w[0].length() >= w[1].length()), "lines longest first");

    // The arc is not one line: whatever lines it gives are short chords.
    let on_arc = |x: f64, y: f64| ((x - 130.0).hypot(y - 80.0) - 20.0).abs() <= 1.5;
    assert!(ff.lines.iter().filter(|l| on_arc(l.x_s, l.y_s)).all(|l| l.length() < 15.0), "{:?}", ff.lines);
    // The run with the depth jump is not a line: its 61 pixels stay points.
    assert!(ff.lines.iter().all(|l| !(l.y_s == 105.0 && l.y_e == 105.0)), "{:?}", ff.lines);
    assert_eq!(ff.points.iter().filter(|p| p.y == 105.0).count(), 61);

    // The isolated points are points; no pixel of the two lines is.
    for &(x, y) in &ISOLATED {
        assert!(ff.points.iter().any(|p| (p.x, p.y) == (f64::from(x), f64::from(y))), "point ({x}, {y})");
    }
    for (a, b, _, _) in [HORIZONTAL, DIAGONAL] {
        let pixels = run(a, b);
        assert!(ff.points.iter().all(|p| !pixels.contains(&(p.x as u32, p.y as u32))), "line pixels left as points");
    }

    // So P (points only) and P+L differ on PLAD.
    let budget = FeatureBudget::unconstrained();
    let p = apply_budget(&ff, &budget, false);
    let pl = apply_budget(&ff, &budget, true);
    assert!(p.lines.is_empty() && pl.lines.len() >= 2);
    // The mesh is still the release's two triangles.
    let uv = std::fs::read_to_string(out.join("lab_1/mesh_uv/000000.csv")).unwrap();
    assert_eq!(uv.lines().filter(|l| !l.trim().is_empty()).count(), 6, "{uv}");
}

/// Under the paper's finite budget the pool keeps the lines as well (longest first) and P's
/// spread-out points.
#[test]
fn a_finite_budget_pools_lines_and_points() {
    let (_dir, _out, ff) = prepare_line_frame(FeatureBudget { max_features: Some(10), ..FeatureBudget::paper() });
    assert!(ff.points.len() >= 10 && ff.lines.len() >= 2, "{} points, {} lines", ff.points.len(), ff.lines.len());
    assert!(ff.lines[0].length() > 99.0);
}
