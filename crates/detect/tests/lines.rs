//! Line segments on rendered anti-aliased polygons with exact edges.

use structmdc_detect::scene::{add_noise, random_scene, render, Polygon};
use structmdc_detect::{evaluate_lines, lines, luma, LineParams, Segment};

/// Distance of a point from the infinite line through a segment.
fn line_distance(s: &Segment, x: f64, y: f64) -> f64 {
    let (dx, dy) = (s.x_e - s.x_s, s.y_e - s.y_s);
    ((x - s.x_s) * dy - (y - s.y_s) * dx).abs() / dx.hypot(dy)
}

#[test]
fn quadrilateral_edges_are_recovered_within_two_pixels() {
    let (w, h) = (160u32, 120u32);
    let quad = Polygon { vertices: vec![(30.3, 25.6), (131.2, 36.1), (119.7, 99.4), (41.5, 91.8)], color: [200, 190, 170] };
    let img = render(w, h, [60, 60, 60], std::slice::from_ref(&quad), 4);
    let gt = quad.edges();
    let segs = lines::detect_segments(&luma(&img), w as usize, h as usize, &LineParams::default()).unwrap();
    let scores = evaluate_lines(&segs, &gt, w, h, 2.0);
    println!("quadrilateral: {} segments, precision {:.4}, recall {:.4}", segs.len(), scores.precision, scores.recall);
    assert!(scores.precision >= 0.98, "{scores:?}");
    assert!(scores.recall >= 0.90, "{scores:?}");
    // Each edge is one segment (fragments merged) lying on it within 1 px and covering most of it.
    for e in &gt {
        let on_edge: Vec<&Segment> =
            segs.iter().filter(|s| line_distance(e, s.x_s, s.y_s) < 1.0 && line_distance(e, s.x_e, s.y_e) < 1.0).collect();
        assert_eq!(on_edge.len(), 1, "edge {e:?}: segments {on_edge:?}");
        assert!(on_edge[0].length() >= 0.85 * e.length(), "edge {e:?} covered by {:?}", on_edge[0]);
    }
}

#[test]
fn noisy_random_scenes_have_high_precision_and_recall() {
    let (w, h) = (160u32, 120u32);
    let (mut p, mut r) = (0.0, 0.0);
    for seed in 0..4 {
        let sc = random_scene(w, h, 2, 2, 40.0, 3.0, seed);
        let segs = lines::detect_segments(&luma(&sc.image), w as usize, h as usize, &LineParams::default()).unwrap();
        let s = evaluate_lines(&segs, &sc.segments, w, h, 2.0);
        p += s.precision / 4.0;
        r += s.recall / 4.0;
    }
    println!("random scenes 160x120, noise 3: precision {p:.4}, recall {r:.4}");
    assert!(p >= 0.95 && r >= 0.80, "precision {p}, recall {r}");
}

#[test]
fn noise_only_image_gives_no_long_lines() {
    let (w, h) = (160u32, 120u32);
    for seed in 0..3 {
        let mut img = render(w, h, [128; 3], &[], 1);
        add_noise(&mut img, 20.0, seed);
        let segs = lines::detect_segments(&luma(&img), w as usize, h as usize, &LineParams::default()).unwrap();
        assert!(segs.len() <= 1, "seed {seed}: {segs:?}");
    }
}

#[test]
fn min_length_and_order() {
    let sc = random_scene(160, 120, 3, 2, 40.0, 2.0, 9);
    let gray = luma(&sc.image);
    let params = LineParams { min_length_px: 30.0, ..Default::default() };
    let segs = lines::detect_segments(&gray, 160, 120, &params).unwrap();
    assert!(!segs.is_empty());
    assert!(segs.iter().all(|s| s.length() >= 30.0));
    assert!(segs.windows(2).all(|p| p[0].length() >= p[1].length()));
    assert_eq!(segs, lines::detect_segments(&gray, 160, 120, &params).unwrap(), "deterministic");
    let capped = lines::detect_segments(&gray, 160, 120, &LineParams { max_segments: 2, ..params }).unwrap();
    assert_eq!(&capped[..], &segs[..2]);
}

#[test]
fn bad_params_are_errors_and_tiny_images_are_empty() {
    let gray = vec![0.0f32; 64 * 48];
    assert!(lines::detect_segments(&gray, 64, 48, &LineParams { scales: vec![], ..Default::default() }).is_err());
    assert!(lines::detect_segments(&gray, 64, 48, &LineParams { scales: vec![1.5], ..Default::default() }).is_err());
    assert!(lines::detect_segments(&gray, 64, 48, &LineParams { min_length_px: f64::NAN, ..Default::default() }).is_err());
    assert!(lines::detect_segments(&[1.0, 2.0], 2, 1, &LineParams::default()).unwrap().is_empty());
    assert!(lines::detect_segments(&gray, 64, 48, &LineParams::default()).unwrap().is_empty());
}

#[test]
fn images_smaller_than_the_lsd_blur_do_not_panic() {
    // lsdetect 0.4.0 panics on these at scale 0.5; the wrapper skips such scales.
    for n in 3..16usize {
        let gray: Vec<f32> = (0..n * n).map(|i| ((i * 37) % 251) as f32).collect();
        let params = LineParams { scales: vec![0.8, 0.5, 0.2], min_length_px: 0.0, ..Default::default() };
        assert!(lines::detect_segments(&gray, n, n, &params).is_ok());
        assert!(lines::detect_segments(&gray, n, 3, &params).is_ok());
    }
}
