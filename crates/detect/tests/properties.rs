//! Random and degenerate input never panics, and the outputs keep their invariants.

use proptest::prelude::*;
use structmdc_detect::{extract_features, sample_depth, Corner, DetectConfig, Detections, Segment};
use structmdc_features::{DepthMap, Intrinsics};

/// Depth values of every kind: valid, zero, negative, NaN, infinite.
fn depth_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => 0.1f32..10.0,
        1 => Just(0.0f32),
        1 => Just(-1.0f32),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
    ]
}

fn coord() -> impl Strategy<Value = f64> {
    prop_oneof![8 => -10.0f64..80.0, 1 => Just(f64::NAN), 1 => Just(f64::INFINITY), 1 => Just(-1e300)]
}

fn check_frame(frame: &structmdc_features::FrameFeatures, cfg: &DetectConfig) {
    // The stored pool: at most the budget's lines, and what each variant's budget takes from it.
    let max = cfg.budget.max_features.unwrap_or(usize::MAX);
    assert!(frame.lines.len() <= max);
    assert!(structmdc_features::apply_budget(frame, &cfg.budget, true).len() <= max);
    assert!(structmdc_features::apply_budget(frame, &cfg.budget, false).len() <= max);
    for p in &frame.points {
        assert!(p.z.is_finite() && p.z > 0.0, "{p:?}");
    }
    for l in &frame.lines {
        assert!(l.z_s.is_finite() && l.z_s > 0.0 && l.z_e.is_finite() && l.z_e > 0.0, "{l:?}");
        assert!(l.length() >= 1.0);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    #[test]
    fn random_images_and_depth_never_panic(
        (w, h, pixels, depth) in (1u32..48, 1u32..40).prop_flat_map(|(w, h)| {
            let n = (w * h) as usize;
            (Just(w), Just(h), proptest::collection::vec(any::<u8>(), n * 3), proptest::collection::vec(depth_value(), n))
        }),
        budget in 0usize..20,
    ) {
        let img = image::RgbImage::from_raw(w, h, pixels).unwrap();
        let depth = DepthMap::from_vec(w, h, depth);
        let mut cfg = DetectConfig::default();
        cfg.budget.max_features = Some(budget);
        cfg.lines.min_length_px = 3.0;
        cfg.corners.min_distance_px = 3.0;
        let (frame, stats) = extract_features(&img, &depth, &Intrinsics::VOID, &cfg).unwrap();
        check_frame(&frame, &cfg);
        prop_assert_eq!(
            stats.points_detected,
            stats.points_kept + stats.points_rejected_out_of_image + stats.points_rejected_invalid_depth
                + stats.points_over_budget
        );
        prop_assert_eq!(
            stats.lines_detected,
            stats.lines_kept + stats.lines_rejected_degenerate + stats.lines_rejected_invalid_along
                + stats.lines_rejected_discontinuity + stats.lines_rejected_invalid_endpoint + stats.lines_over_budget
        );
    }

    #[test]
    fn arbitrary_detections_never_panic(
        corners in proptest::collection::vec((coord(), coord(), -1.0f64..10.0), 0..30),
        segs in proptest::collection::vec((coord(), coord(), coord(), coord()), 0..30),
        depth in proptest::collection::vec(depth_value(), 64 * 48),
    ) {
        let d = Detections {
            width: 64,
            height: 48,
            corners: corners.into_iter().map(|(x, y, response)| Corner { x, y, response }).collect(),
            segments: segs.into_iter().map(|(a, b, c, e)| Segment::new(a, b, c, e)).collect(),
        };
        let depth = DepthMap::from_vec(64, 48, depth);
        let cfg = DetectConfig::default();
        let (frame, _) = sample_depth(&d, &depth, &Intrinsics::VOID, &cfg).unwrap();
        check_frame(&frame, &cfg);
    }
}

#[test]
fn config_round_trips_through_json_and_partial_configs_parse() {
    let cfg = DetectConfig::default();
    let text = serde_json::to_string_pretty(&cfg).unwrap();
    let back: DetectConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, cfg);
    let partial: DetectConfig = serde_json::from_str(r#"{"budget": {"max_features": 100}, "lines": {"scales": [1.0]}}"#).unwrap();
    assert_eq!(partial.budget.max_features, Some(100));
    assert_eq!(partial.budget.line_share, cfg.budget.line_share);
    assert_eq!(partial.lines.scales, vec![1.0]);
    assert_eq!(partial.corners, cfg.corners);
    let stats = structmdc_detect::SamplingStats { lines_kept: 3, ..Default::default() };
    let mut total = stats;
    total += stats;
    assert_eq!(total.lines_kept, 6);
    let _: structmdc_detect::SamplingStats = serde_json::from_str(&serde_json::to_string(&total).unwrap()).unwrap();
}
