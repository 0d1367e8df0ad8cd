//! The feature budget at preparation: the features JSON is a P-ready pool in rank order (the 150
//! strongest Shi-Tomasi points, 25 px apart, for KBNet's P), the PNGs hold the paper's P+L+M
//! input, and `unconstrained` keeps every detected feature and says so in the manifest.

mod common;

use structmdc_detect::extract_features;
use structmdc_features::{
    apply_budget, read_depth_png, read_features_json, read_intrinsics, read_rgb, read_validity_png, write_rgb, FeatureBudget,
    FrameFeatures, RgbImage, VoidDataset,
};
use structmdc_prepare::{prepare_void, PreparePladConfig, PrepareReport};

/// The same features up to the features JSON's decimal round trip, in the same order.
fn same(a: &FrameFeatures, b: &FrameFeatures) -> bool {
    let c = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(1.0);
    a.points.len() == b.points.len()
        && a.lines.len() == b.lines.len()
        && a.points.iter().zip(&b.points).all(|(p, q)| c(p.x, q.x) && c(p.y, q.y) && c(p.z, q.z))
        && a.lines
            .iter()
            .zip(&b.lines)
            .all(|(l, m)| c(l.x_s, m.x_s) && c(l.y_s, m.y_s) && c(l.z_s, m.z_s) && c(l.x_e, m.x_e) && c(l.y_e, m.y_e) && c(l.z_e, m.z_e))
}

/// A checkerboard of 16 px squares with pseudo-random gray levels: corners at every vertex, of
/// varied strength, far more than 150 even 25 px apart (the plain synthetic walls give ~100).
fn textured(w: u32, h: u32, seed: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let (i, j) = (x / 16, y / 16);
        let v = ((i.wrapping_mul(73_856_093) ^ j.wrapping_mul(19_349_663) ^ seed.wrapping_mul(83_492_791)) % 251) as u8;
        image::Rgb([v, v, v])
    })
}

#[test]
fn the_features_json_is_a_p_ready_pool_of_150_ranked_points_25_px_apart() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 2, 640, 480);
    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    for (n, s) in ds.train.iter().enumerate() {
        write_rgb(&s.image, &textured(640, 480, n as u32)).unwrap();
    }
    let out = dir.path().join("prepared");
    let cfg = common::void_cfg(&synth.root, &out, 1);
    assert_eq!(cfg.detect.corners.min_distance_px, 25.0, "UV-SLAM's minimum distance is the default");
    let report = prepare_void(&cfg).unwrap();
    assert_eq!(report.failed, 0, "{}", report.summary());
    assert_eq!(report.budget, FeatureBudget::paper());
    for s in &ds.train {
        let f = |kind: &str, ext: &str| out.join(&s.sequence).join(kind).join(format!("{}.{ext}", s.timestamp));
        let ff = read_features_json(f("features", "json")).unwrap();
        // Every detected and depth-sampled feature, ranked (strongest points, longest lines first).
        let rgb = read_rgb(&s.image).unwrap();
        let gt = read_depth_png(&s.ground_truth).unwrap();
        let k = read_intrinsics(&s.intrinsics).unwrap();
        let mut all = cfg.detect.clone();
        all.budget = FeatureBudget::unconstrained();
        let (every, _) = extract_features(&rgb, &gt, &k, &all).unwrap();
        assert!(every.points.len() >= 150, "the synthetic frame has {} valid corners", every.points.len());

        // P gets the 150 strongest points, in rank order, at least 25 px apart.
        let p = apply_budget(&ff, &FeatureBudget::paper(), false);
        assert_eq!(p.points.len(), 150, "P's input: {} points", p.points.len());
        let mut top = every.clone();
        top.points.truncate(150);
        top.lines.clear();
        assert!(same(&p, &top), "P's points are the 150 strongest, strongest first");
        for (i, a) in p.points.iter().enumerate() {
            for b in &p.points[i + 1..] {
                assert!((a.x - b.x).hypot(a.y - b.y) >= 25.0, "{a:?} and {b:?} closer than 25 px");
            }
        }
        // Lines: the 150 longest, longest first.
        let mut longest = every.clone();
        longest.points.clear();
        longest.lines.truncate(150);
        let mut stored_lines = ff.clone();
        stored_lines.points.clear();
        assert!(same(&stored_lines, &longest), "the stored lines are the 150 longest");
        assert!(ff.lines.windows(2).all(|w| w[0].length() >= w[1].length()));
        // P+L (and the mesh rows) get from the pool exactly what all the detections would give.
        let pl = apply_budget(&ff, &FeatureBudget::paper(), true);
        assert!(same(&pl, &apply_budget(&every, &FeatureBudget::paper(), true)));
        assert!(pl.len() <= 150 && !pl.lines.is_empty());
        // The sparse depth holds the P+L+M input: its points carry depth, P's extra points do not.
        let validity = read_validity_png(f("validity_map", "png")).unwrap();
        for q in &pl.points {
            assert!(validity.get(q.x.round() as u32, q.y.round() as u32));
        }
        let pixel_only_in_p = p.points.iter().any(|q| !pl.points.contains(q) && !validity.get(q.x as u32, q.y as u32));
        assert!(pixel_only_in_p, "the PNGs are the budgeted P+L+M input, not P's points");
    }
    let pf = &report.features.per_frame;
    assert_eq!(pf.frames, 2);
    assert!(pf.points.min >= 150 && pf.input_points.max + pf.input_lines.max <= 300, "{pf:?}");
    assert_eq!(pf.points.total, report.features.points);
}

#[test]
fn unconstrained_keeps_every_detected_feature_and_the_manifest_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 2, 320, 240);
    let out = dir.path().join("prepared");
    let mut cfg = common::void_cfg(&synth.root, &out, 1);
    cfg.detect.budget = FeatureBudget::unconstrained();
    cfg.detect.corners.min_distance_px = 5.0; // many corners: more than the paper's 150
    let report = prepare_void(&cfg).unwrap();
    assert_eq!(report.failed, 0, "{}", report.summary());
    assert_eq!(report.budget, FeatureBudget::unconstrained());
    assert_eq!((report.features.detect.points_over_budget, report.features.detect.lines_over_budget), (0, 0));
    let manifest: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert!(manifest["budget"]["max_features"].is_null(), "{}", manifest["budget"]);
    assert!(manifest["config"]["detect"]["budget"]["max_features"].is_null());
    let back: PrepareReport = serde_json::from_value(manifest.clone()).unwrap();
    assert_eq!(back.features.per_frame, report.features.per_frame);
    assert_eq!(manifest["features"]["per_frame"]["frames"], 2);

    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    let mut most = 0;
    for s in &ds.train {
        let ff = read_features_json(out.join(&s.sequence).join("features").join(format!("{}.json", s.timestamp))).unwrap();
        let rgb = read_rgb(&s.image).unwrap();
        let gt = read_depth_png(&s.ground_truth).unwrap();
        let (every, stats) = extract_features(&rgb, &gt, &read_intrinsics(&s.intrinsics).unwrap(), &cfg.detect).unwrap();
        assert!(same(&ff, &every), "every feature is stored");
        assert_eq!(ff.points.len(), stats.points_detected - stats.points_rejected_out_of_image - stats.points_rejected_invalid_depth);
        most = most.max(ff.len());
        // The PNGs: everything, less the points beside lines (the rule's near-line skip).
        let input = apply_budget(&ff, &FeatureBudget::unconstrained(), true);
        assert_eq!(input.lines, ff.lines);
    }
    assert!(most > 150, "unconstrained goes past the paper's budget: {most}");
    assert_eq!(
        report.features.per_frame.points.total + report.features.per_frame.lines.total,
        report.features.points + report.features.lines
    );
    // PLAD's default is unconstrained, as in the paper.
    assert_eq!(PreparePladConfig::default().budget, FeatureBudget::unconstrained());
}
