//! Ground-truth depth sampling on depth maps with known planes and steps, and the budget.

use structmdc_detect::{sample_depth, Corner, DetectConfig, Detections, FeatureBudget, Segment};
use structmdc_features::{apply_budget, DepthMap, Intrinsics};

const W: u32 = 160;
const H: u32 = 120;

/// Inverse depth affine in the pixel coordinates: a plane seen by a pinhole camera.
fn plane(a: f64, bx: f64, by: f64) -> impl Fn(u32, u32) -> f64 {
    move |x, y| 1.0 / (a + bx * x as f64 + by * y as f64)
}

fn depth_from(f: impl Fn(u32, u32) -> f64) -> DepthMap {
    let mut d = DepthMap::zeros(W, H);
    for y in 0..H {
        for x in 0..W {
            d.set(x, y, f(x, y) as f32);
        }
    }
    d
}

/// Left of x = 80: a tilted plane around 2 m; from x = 80 on: a plane around 3.3 m.
fn two_planes() -> DepthMap {
    let near = plane(0.5, 0.0005, 0.0002);
    let far = plane(0.3, 0.0, 0.0001);
    depth_from(|x, y| if x < 80 { near(x, y) } else { far(x, y) })
}

fn dets(corners: Vec<Corner>, segments: Vec<Segment>) -> Detections {
    Detections { width: W, height: H, corners, segments }
}

fn corner(x: f64, y: f64, response: f64) -> Corner {
    Corner { x, y, response }
}

#[test]
fn line_across_a_depth_step_is_rejected_and_one_on_a_plane_is_kept() {
    let depth = two_planes();
    let cfg = DetectConfig::default();
    let across = Segment::new(40.0, 60.0, 120.0, 60.0);
    let on_plane = Segment::new(10.0, 20.0, 60.0, 100.0);
    let (frame, stats) = sample_depth(&dets(vec![], vec![across, on_plane]), &depth, &Intrinsics::VOID, &cfg).unwrap();
    assert_eq!(stats.lines_rejected_discontinuity, 1, "{stats:?}");
    assert_eq!(stats.lines_kept, 1);
    assert_eq!(frame.lines.len(), 1);
    let l = frame.lines[0];
    assert_eq!((l.x_s, l.y_s, l.x_e, l.y_e), (10.0, 20.0, 60.0, 100.0), "no shrink needed");
    assert_eq!(l.z_s, depth.get(10, 20) as f64);
    assert_eq!(l.z_e, depth.get(60, 100) as f64);
    // The straight 3D line's depth matches GT in the middle too.
    let mid = l.depth_at(0.5);
    assert!((mid - depth.get(35, 60) as f64).abs() < 1e-4 * mid, "{mid} vs {}", depth.get(35, 60));
    assert_eq!(frame.width, W);
    assert_eq!(frame.intrinsics, Intrinsics::VOID);
}

#[test]
fn fitted_endpoint_depth_mode_agrees_on_a_plane() {
    let depth = two_planes();
    let mut cfg = DetectConfig::default();
    cfg.sampling.endpoint_depth = structmdc_detect::EndpointDepth::Fit;
    let (frame, _) = sample_depth(&dets(vec![], vec![Segment::new(10.0, 20.0, 60.0, 100.0)]), &depth, &Intrinsics::VOID, &cfg).unwrap();
    let l = frame.lines[0];
    // GT is read at the nearest pixels along the line, so the fit is exact only to ~1e-4.
    assert!((l.z_s / depth.get(10, 20) as f64 - 1.0).abs() < 1e-3 && (l.z_e / depth.get(60, 100) as f64 - 1.0).abs() < 1e-3, "{l:?}");
}

#[test]
fn line_on_an_occluding_boundary_takes_the_nearer_surface() {
    // Foreground at 1.5 m for x < 80, background at 4 m; the detected edge rounds onto the
    // background column 80.
    let depth = depth_from(|x, _| if x < 80 { 1.5 } else { 4.0 });
    let (frame, stats) =
        sample_depth(&dets(vec![], vec![Segment::new(79.6, 10.0, 79.6, 110.0)]), &depth, &Intrinsics::VOID, &DetectConfig::default())
            .unwrap();
    assert_eq!(stats.lines_kept, 1, "{stats:?}");
    assert_eq!((frame.lines[0].z_s, frame.lines[0].z_e), (1.5, 1.5));
    // Without reading across, the same line takes the background.
    let mut cfg = DetectConfig::default();
    cfg.sampling.across_radius_px = 0;
    let (frame, _) = sample_depth(&dets(vec![], vec![Segment::new(79.6, 10.0, 79.6, 110.0)]), &depth, &Intrinsics::VOID, &cfg).unwrap();
    assert_eq!(frame.lines[0].z_s, 4.0);
}

#[test]
fn endpoints_shrink_past_invalid_gt_within_the_allowance_only() {
    let base = two_planes();
    // Column 10 has no GT: a line starting there moves 1 px inward.
    let mut depth = base.clone();
    for y in 0..H {
        depth.set(10, y, 0.0);
    }
    let seg = Segment::new(10.0, 50.0, 70.0, 50.0);
    let (frame, stats) = sample_depth(&dets(vec![], vec![seg]), &depth, &Intrinsics::VOID, &DetectConfig::default()).unwrap();
    assert_eq!((stats.lines_kept, stats.lines_endpoints_shrunk), (1, 1), "{stats:?}");
    let l = frame.lines[0];
    assert_eq!((l.x_s, l.y_s, l.x_e), (11.0, 50.0, 70.0));
    assert_eq!(l.z_s, base.get(11, 50) as f64);

    // Columns 10..=14 invalid: more than the 2 px allowance.
    for x in 10..=14 {
        for y in 0..H {
            depth.set(x, y, 0.0);
        }
    }
    let (frame, stats) = sample_depth(&dets(vec![], vec![seg]), &depth, &Intrinsics::VOID, &DetectConfig::default()).unwrap();
    assert!(frame.lines.is_empty());
    assert_eq!(stats.lines_rejected_invalid_endpoint, 1, "{stats:?}");

    // An endpoint on the far side of the step (GT valid but of another surface) also shrinks.
    let (frame, stats) =
        sample_depth(&dets(vec![], vec![Segment::new(20.0, 30.0, 80.0, 30.0)]), &base, &Intrinsics::VOID, &DetectConfig::default())
            .unwrap();
    assert_eq!(stats.lines_kept, 1, "{stats:?}");
    assert_eq!(frame.lines[0].x_e, 79.0);
    assert_eq!(frame.lines[0].z_e, base.get(79, 30) as f64);
}

#[test]
fn mostly_invalid_lines_are_rejected_and_out_of_image_parts_clipped() {
    let mut depth = two_planes();
    for x in 20..50 {
        for y in 0..H {
            depth.set(x, y, 0.0);
        }
    }
    let segs = vec![
        Segment::new(10.0, 40.0, 70.0, 40.0),   // half on the hole
        Segment::new(-30.0, 80.0, 15.0, 80.0),  // clipped to x in [0, 15]
        Segment::new(-30.0, -5.0, 300.0, -5.0), // entirely above the image
        Segment::new(f64::NAN, 1.0, 2.0, 3.0),  // garbage
    ];
    let (frame, stats) = sample_depth(&dets(vec![], segs), &depth, &Intrinsics::VOID, &DetectConfig::default()).unwrap();
    assert_eq!(stats.lines_rejected_invalid_along, 1, "{stats:?}");
    assert_eq!(stats.lines_rejected_degenerate, 2, "{stats:?}");
    assert_eq!(frame.lines.len(), 1);
    assert_eq!((frame.lines[0].x_s, frame.lines[0].x_e), (0.0, 15.0));
}

#[test]
fn points_take_gt_and_reject_zero_gt_and_outside() {
    let mut depth = two_planes();
    depth.set(30, 30, 0.0);
    let corners = vec![corner(30.0, 30.0, 5.0), corner(100.0, 50.0, 4.0), corner(-3.0, 10.0, 3.0), corner(40.2, 70.4, 2.0)];
    let (frame, stats) = sample_depth(&dets(corners.clone(), vec![]), &depth, &Intrinsics::VOID, &DetectConfig::default()).unwrap();
    assert_eq!(stats.points_rejected_invalid_depth, 1, "{stats:?}");
    assert_eq!(stats.points_rejected_out_of_image, 1);
    assert_eq!(stats.points_kept, 2);
    assert_eq!(frame.points[0].z, depth.get(100, 50) as f64);
    assert_eq!((frame.points[1].x, frame.points[1].y, frame.points[1].z), (40.2, 70.4, depth.get(40, 70) as f64));

    // 3x3 median of valid values: next to the hole, the hole does not count.
    let mut cfg = DetectConfig::default();
    cfg.sampling.point_median_radius = 1;
    let flat = depth_from(|x, y| if (x, y) == (31, 31) { 9.0 } else { 2.0 });
    let (frame, _) = sample_depth(&dets(vec![corner(30.0, 30.0, 1.0)], vec![]), &flat, &Intrinsics::VOID, &cfg).unwrap();
    assert_eq!(frame.points[0].z, 2.0, "median ignores the outlier");

    // A depth range bound is applied like invalid GT.
    cfg.sampling.max_depth_m = Some(1.0);
    let (frame, stats) = sample_depth(&dets(vec![corner(30.0, 30.0, 1.0)], vec![]), &flat, &Intrinsics::VOID, &cfg).unwrap();
    assert!(frame.points.is_empty());
    assert_eq!(stats.points_rejected_invalid_depth, 1);
}

#[test]
fn size_mismatches_are_errors() {
    let d = dets(vec![], vec![]);
    assert!(sample_depth(&d, &DepthMap::zeros(W + 1, H), &Intrinsics::VOID, &DetectConfig::default()).is_err());
    let bad = DepthMap { width: W, height: H, data: vec![1.0; 5] };
    assert!(sample_depth(&d, &bad, &Intrinsics::VOID, &DetectConfig::default()).is_err());
    let mut cfg = DetectConfig::default();
    cfg.sampling.max_rel_residual = f64::NAN;
    assert!(sample_depth(&d, &two_planes(), &Intrinsics::VOID, &cfg).is_err());
}

/// Many valid candidates: 300 corners on a 10 px lattice-ish spread, 200 horizontal lines.
fn crowd() -> Detections {
    let corners = (0..300).map(|i| corner(3.0 + (i % 30) as f64 * 5.0, 3.0 + (i / 30) as f64 * 11.0, 1000.0 - i as f64)).collect();
    let segments = (0..200)
        .map(|i| {
            let y = 2.0 + (i % 100) as f64 * 1.15;
            let x0 = if i < 100 { 2.0 } else { 100.0 };
            Segment::new(x0, y, x0 + 20.0 + (i as f64) * 0.15, y)
        })
        .collect();
    dets(corners, segments)
}

#[test]
fn the_pool_keeps_150_ranked_points_and_150_ranked_lines_and_the_budget_takes_150_in_total() {
    let depth = depth_from(|_, _| 2.0);
    let d = crowd();
    let mut cfg = DetectConfig::default();
    cfg.budget.point_line_min_distance_px = 0.0;
    let (frame, stats) = sample_depth(&d, &depth, &Intrinsics::VOID, &cfg).unwrap();
    // The stored pool: the 150 strongest points (P's input) and the 150 longest lines.
    assert_eq!((frame.points.len(), frame.lines.len()), (150, 150));
    assert_eq!(stats.lines_over_budget, 50);
    assert_eq!(stats.points_over_budget, 150);
    assert_eq!((stats.points_kept, stats.lines_kept), (150, 150));
    // Strongest first (the crowd's responses fall with the index), longest first.
    let want: Vec<(f64, f64)> = d.corners[..150].iter().map(|c| (c.x, c.y)).collect();
    assert_eq!(frame.points.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>(), want);
    assert!(frame.lines.windows(2).all(|w| w[0].length() >= w[1].length()));
    let min_kept = frame.lines.iter().map(|l| l.x_e - l.x_s).fold(f64::INFINITY, f64::min);
    assert!(min_kept >= 20.0 + 50.0 * 0.15 - 1e-9, "shortest kept line {min_kept}");
    // What each variant gets from the pool: P the 150 points, P+L 75 lines and 75 points.
    let p = apply_budget(&frame, &cfg.budget, false);
    assert_eq!((p.points.len(), p.lines.len()), (150, 0));
    let pl = apply_budget(&frame, &cfg.budget, true);
    assert_eq!((pl.lines.len(), pl.points.len()), (75, 75));
    assert_eq!(pl.points[..], frame.points[..75]);

    // Same input, same output; reversed input order, same output (no ties here).
    assert_eq!(sample_depth(&d, &depth, &Intrinsics::VOID, &cfg).unwrap().0, frame);
    let mut rev = d.clone();
    rev.corners.reverse();
    rev.segments.reverse();
    assert_eq!(sample_depth(&rev, &depth, &Intrinsics::VOID, &cfg).unwrap().0, frame);

    // Points near kept lines: P+L skips them (counted), the pool keeps them for P, and the pool
    // gives P+L exactly what all the detections would.
    let cfg2 = DetectConfig::default();
    let (frame2, stats2) = sample_depth(&d, &depth, &Intrinsics::VOID, &cfg2).unwrap();
    assert!(stats2.points_rejected_near_line > 0);
    let pl2 = apply_budget(&frame2, &cfg2.budget, true);
    assert!(pl2.len() <= 150);
    for p in &pl2.points {
        assert!(pl2.lines.iter().all(|l| Segment::from(l).distance_to(p.x, p.y) >= 2.0));
    }
    let mut all = cfg2.clone();
    all.budget = FeatureBudget::unconstrained();
    let (everything, _) = sample_depth(&d, &depth, &Intrinsics::VOID, &all).unwrap();
    assert_eq!((everything.points.len(), everything.lines.len()), (300, 200));
    assert_eq!(apply_budget(&everything, &cfg2.budget, true), pl2);
    assert_eq!(apply_budget(&everything, &cfg2.budget, false), apply_budget(&frame2, &cfg2.budget, false));
}

#[test]
fn lines_fill_the_budget_when_points_run_out() {
    let depth = depth_from(|_, _| 2.0);
    let mut d = crowd();
    d.corners.truncate(10);
    let mut cfg = DetectConfig::default();
    cfg.budget.point_line_min_distance_px = 0.0;
    let (frame, _) = sample_depth(&d, &depth, &Intrinsics::VOID, &cfg).unwrap();
    assert_eq!((frame.points.len(), frame.lines.len()), (10, 150));
    let pl = apply_budget(&frame, &cfg.budget, true);
    assert_eq!((pl.points.len(), pl.lines.len()), (10, 140));
    cfg.budget.max_features = Some(40);
    cfg.budget.line_share = 0.0;
    let (frame, _) = sample_depth(&d, &depth, &Intrinsics::VOID, &cfg).unwrap();
    assert_eq!((frame.points.len(), frame.lines.len()), (10, 40));
    let pl = apply_budget(&frame, &cfg.budget, true);
    assert_eq!((pl.points.len(), pl.lines.len()), (10, 30));
    cfg.budget.max_features = Some(0);
    assert!(sample_depth(&d, &depth, &Intrinsics::VOID, &cfg).unwrap().0.is_empty());
}
