//! Synthetic VOID set -> prepare_void: every output exists and reads back consistently, the
//! lists are right, and the constrained mesh depth beats the points-only scaffold.

mod common;

use structmdc_features::{
    apply_budget, read_depth_png, read_features_json, read_intrinsics, read_list_raw, read_pose, read_rgb, read_validity_png, VoidDataset,
};
use structmdc_mesh::read_mesh_uv_csv;
use structmdc_prepare::{compare_sketch_to_scaffold, prepare_void, FillMode, PointSource, PrepareReport};

#[test]
fn synthetic_void_prepares_reads_back_and_mesh_beats_scaffold() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 2, 6, 160, 120);
    let out = dir.path().join("prepared");
    let cfg = common::void_cfg(&synth.root, &out, 2);
    let report = prepare_void(&cfg).unwrap();
    let frames = common::listed_frames(&synth.root);
    assert_eq!(frames.len(), 12);
    assert_eq!((report.failed, report.skipped, report.prepared), (0, 0, 12), "{}", report.summary());
    assert_eq!((report.train_frames, report.test_frames), (6, 6));
    assert!(report.features.points > 0 && report.features.lines > 0, "{:?}", report.features);
    assert!(report.timing.frames_per_s > 0.0);

    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    let mut points = 0;
    let mut lines = 0;
    for s in ds.train.iter().chain(ds.test.iter()) {
        for p in common::frame_outputs(&out, &s.sequence, &s.timestamp) {
            assert!(p.is_file(), "missing {}", p.display());
        }
        let f = |kind: &str, ext: &str| out.join(&s.sequence).join(kind).join(format!("{}.{ext}", s.timestamp));
        // Carried inputs are byte-identical.
        assert_eq!(std::fs::read(f("image", "png")).unwrap(), std::fs::read(&s.image).unwrap());
        assert_eq!(std::fs::read(f("ground_truth", "png")).unwrap(), std::fs::read(&s.ground_truth).unwrap());
        assert_eq!(read_pose(f("absolute_pose", "txt")).unwrap(), read_pose(s.absolute_pose.as_ref().unwrap()).unwrap());
        let k = read_intrinsics(out.join(&s.sequence).join("K.txt")).unwrap();
        assert_eq!(k, synth.intrinsics);
        let rgb = read_rgb(f("image", "png")).unwrap();
        assert_eq!(rgb.dimensions(), (160, 120));

        let ff = read_features_json(f("features", "json")).unwrap();
        assert_eq!((ff.width, ff.height), (160, 120));
        assert_eq!(ff.intrinsics, k);
        // The pool: P's 150 points at most (more only where P+L reaches below them), 150 lines.
        assert!(ff.lines.len() <= 150, "pool: {} lines", ff.lines.len());
        points += ff.points.len();
        lines += ff.lines.len();
        // The PNGs hold the paper's P+L+M input: 150 features in total.
        let input = apply_budget(&ff, &report.budget, true);
        assert!(input.len() <= 150, "budget: {} features", input.len());

        let sparse = read_depth_png(f("sparse_depth", "png")).unwrap();
        let validity = read_validity_png(f("validity_map", "png")).unwrap();
        assert_eq!(validity.data, sparse.valid_mask(), "validity == sparse depth > 0");
        // Every input point's pixel carries depth in the sparse map.
        for p in &input.points {
            assert!(sparse.get(p.x.round() as u32, p.y.round() as u32) > 0.0);
        }
        assert!(validity.count() >= input.points.len());

        let md = read_depth_png(f("mesh_depth", "png")).unwrap();
        let mask = read_validity_png(f("mesh_mask", "png")).unwrap();
        assert_eq!(mask.data, md.valid_mask(), "mesh mask == mesh depth > 0");
        let tris = read_mesh_uv_csv(&f("mesh_uv", "csv")).unwrap();
        if input.len() >= 3 {
            assert!(!tris.is_empty() && mask.count() > 0);
        }
        // Triangle corners are feature positions inside the image.
        for t in &tris {
            for [x, y] in t {
                assert!((-0.5..160.0).contains(x) && (-0.5..120.0).contains(y));
            }
        }
    }
    assert_eq!((points, lines), (report.features.points, report.features.lines));

    // Lists: synth_000 is the training sequence (6 frames, offset 2: 2 triplets), synth_001 the test one.
    let trip = std::fs::read_to_string(out.join("train_triplets.txt")).unwrap();
    let trip: Vec<&str> = trip.lines().collect();
    assert_eq!(trip.len(), 2);
    assert_eq!(report.train_triplets, 2);
    let train_ts: Vec<&str> = ds.train.iter().map(|s| s.timestamp.as_str()).collect();
    assert_eq!(trip[0], format!("synth_000/{} synth_000/{} synth_000/{}", train_ts[0], train_ts[2], train_ts[4]));
    let test: Vec<String> = read_list_raw(out.join("test_frames.txt")).unwrap().iter().map(|p| p.display().to_string()).collect();
    let want: Vec<String> = ds.test.iter().map(|s| format!("{}/{}", s.sequence, s.timestamp)).collect();
    assert_eq!(test, want);

    // The manifest is the report.
    let mut manifest: PrepareReport = serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    // Timings are f64 sums: JSON keeps them to about the last bit only.
    assert!((manifest.timing.frames_per_s - report.timing.frames_per_s).abs() < 1e-6 * report.timing.frames_per_s);
    manifest.timing = report.timing.clone();
    assert_eq!(manifest, report);
    assert_eq!(manifest.config["density"], 150);
    assert!(manifest.features.mesh.points_in > 0);

    // The structural sketch against the points-only Delaunay scaffold, on the prepared frames.
    let cmp = compare_sketch_to_scaffold(&out, &cfg.mesh, FillMode::Plane).unwrap();
    assert_eq!(cmp.frames, 12);
    assert!(cmp.pixels > 1000, "{cmp:?}");
    assert!(cmp.mesh_mae_mm < cmp.scaffold_mae_mm, "mesh depth should beat the scaffold: {cmp:?}");
}

#[test]
fn void_points_keep_vio_depth_and_add_lines() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 3, 160, 120);
    let out = dir.path().join("prepared");
    let mut cfg = common::void_cfg(&synth.root, &out, 1);
    cfg.points = PointSource::Void;
    cfg.mode = FillMode::ImageLinear;
    let report = prepare_void(&cfg).unwrap();
    // One sequence is listed in both splits: prepared once, listed in both.
    assert_eq!((report.prepared, report.failed, report.train_frames, report.test_frames), (3, 0, 3, 3));
    assert_eq!(report.train_triplets, 1);
    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    let mut lines = 0;
    for s in &ds.train {
        let ff = read_features_json(out.join(&s.sequence).join("features").join(format!("{}.json", s.timestamp))).unwrap();
        let sparse = read_depth_png(&s.sparse_depth).unwrap();
        let vio: Vec<(u32, u32, f32)> = (0..sparse.height)
            .flat_map(|y| (0..sparse.width).map(move |x| (x, y)))
            .filter(|&(x, y)| sparse.get(x, y) > 0.0)
            .map(|(x, y)| (x, y, sparse.get(x, y)))
            .collect();
        assert_eq!(ff.points.len(), vio.len());
        // Every VIO point, depth as given, in farthest-point order (so a budget's prefix of them
        // is spread over the image): sorted back to raster order they are the VIO points.
        let mut stored: Vec<(u32, u32, f32)> = ff.points.iter().map(|p| (p.x as u32, p.y as u32, p.z as f32)).collect();
        stored.sort_by_key(|&(x, y, _)| (y, x));
        assert_eq!(stored, vio, "VIO positions and depth as given");
        let d2 = |p: &structmdc_features::PointFeature| (p.x - 79.5).powi(2) + (p.y - 59.5).powi(2);
        assert!(ff.points.iter().all(|p| d2(&ff.points[0]) <= d2(p)), "the first point is the one nearest the centre");
        assert!(ff.lines.len() <= 150);
        lines += ff.lines.len();
    }
    assert!(lines > 0, "detected lines are added to the VIO points");
    assert_eq!(report.features.detect.points_kept, 0, "no corners detected in void mode");
}
