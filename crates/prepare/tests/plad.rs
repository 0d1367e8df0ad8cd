//! A small fake PLAD tree (planar scenes, a grid of SLAM points, its triangles as `mesh_uv`):
//! prepare_plad rebuilds the authors' mesh from the CSV with depth looked up in the sparse depth,
//! and on a plane the mesh depth is the ground truth.

use std::io::Write;
use std::path::Path;

use structmdc_features::{
    read_depth_png, read_features_json, read_intrinsics, read_validity_png, write_depth_png, write_rgb,
    write_validity_png, DepthMap, Intrinsics, Mask, RgbImage,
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
    write_rgb(seq.join("image").join(format!("{ts}.png")), &img).unwrap();
    write_depth_png(seq.join("ground_truth").join(format!("{ts}.png")), &gt).unwrap();
    write_depth_png(seq.join("sparse_depth").join(format!("{ts}.png")), &sparse).unwrap();
    write_validity_png(seq.join("validity_map").join(format!("{ts}.png")), &validity).unwrap();
    std::fs::create_dir_all(seq.join("mesh_uv")).unwrap();
    let mut csv = std::fs::File::create(seq.join("mesh_uv").join(format!("{ts}.csv"))).unwrap();
    for r in rows.windows(2) {
        for c in grid.windows(2) {
            let (x0, x1, y0, y1) = (c[0], c[1], r[0], r[1]);
            for (x, y) in [(x0, y0), (x1, y0), (x1, y1), (x0, y0), (x1, y1), (x0, y1)] {
                writeln!(csv, "{x},{y}").unwrap();
            }
        }
    }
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
    // lab_1 has 4 frames, offset 1: triplets (0,1,2) and (1,2,3), the second uses the failed frame.
    assert_eq!(std::fs::read_to_string(out.join("train_triplets.txt")).unwrap(), "lab_1/000000 lab_1/000001 lab_1/000002\n");
    assert_eq!(
        std::fs::read_to_string(out.join("test_frames.txt")).unwrap(),
        "corridor_3/000000\ncorridor_3/000001\ncorridor_3/000002\n"
    );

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
