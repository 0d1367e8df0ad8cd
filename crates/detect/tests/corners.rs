//! Shi-Tomasi corners on rendered images with known corner positions.

use structmdc_detect::corners::{min_eigen_response, shi_tomasi};
use structmdc_detect::scene::{random_scene, render, Polygon};
use structmdc_detect::{luma, CornerParams};

/// Two rectangles whose edges lie on pixel boundaries: pixels 20..=60 x 20..=50 and 90..=140 x
/// 60..=100 are fully covered. The true corners are at the half-pixel positions.
fn rectangles() -> (Vec<f32>, usize, usize, Vec<(f64, f64)>) {
    let (w, h) = (160u32, 120u32);
    let polys = [Polygon::rect(19.5, 19.5, 60.5, 50.5, [210, 200, 190]), Polygon::rect(89.5, 59.5, 140.5, 100.5, [20, 30, 40])];
    let img = render(w, h, [110, 110, 110], &polys, 4);
    let truth = polys.iter().flat_map(|p| p.vertices.clone()).collect();
    (luma(&img), w as usize, h as usize, truth)
}

fn nearest(truth: &[(f64, f64)], x: f64, y: f64) -> f64 {
    truth.iter().map(|&(tx, ty)| (tx - x).hypot(ty - y)).fold(f64::INFINITY, f64::min)
}

#[test]
fn rectangle_corners_are_found_and_nothing_else() {
    let (gray, w, h, truth) = rectangles();
    for subpixel in [false, true] {
        let params = CornerParams { subpixel, ..Default::default() };
        let corners = shi_tomasi(&gray, w, h, &params);
        // Every corner sits on a true corner: none on the straight edges or the flat areas.
        for c in &corners {
            let d = nearest(&truth, c.x, c.y);
            assert!(d <= 1.5, "corner {c:?} is {d:.2} px from every rectangle corner");
        }
        // And every true corner is found.
        for &(tx, ty) in &truth {
            let d = corners.iter().map(|c| (c.x - tx).hypot(c.y - ty)).fold(f64::INFINITY, f64::min);
            assert!(d <= 1.5, "true corner ({tx}, {ty}) missed (nearest {d:.2} px), corners {corners:?}");
        }
        assert_eq!(corners.len(), 8, "{corners:?}");
        assert!(corners.windows(2).all(|p| p[0].response >= p[1].response), "strongest first");
    }
}

#[test]
fn straight_edges_have_zero_response() {
    let (gray, w, h, _) = rectangles();
    let eig = min_eigen_response(&gray, w, h, 3);
    let max = eig.iter().copied().fold(0f32, f32::max);
    // Middle of the top edge of the first rectangle, and a flat spot.
    assert!(eig[20 * w + 40] < 1e-3 * max, "edge response {}", eig[20 * w + 40] / max);
    assert_eq!(eig[5 * w + 5], 0.0);
    assert!(eig.iter().all(|v| v.is_finite() && *v >= 0.0));
}

#[test]
fn min_distance_and_max_count_are_respected() {
    let sc = random_scene(160, 120, 4, 3, 30.0, 4.0, 3);
    let gray = luma(&sc.image);
    for min_d in [25.0, 10.0] {
        let params = CornerParams { min_distance_px: min_d, ..Default::default() };
        let corners = shi_tomasi(&gray, 160, 120, &params);
        assert!(corners.len() >= 8, "only {} corners at min distance {min_d}", corners.len());
        for (i, a) in corners.iter().enumerate() {
            for b in &corners[i + 1..] {
                let d = (a.x - b.x).hypot(a.y - b.y);
                assert!(d >= min_d, "{a:?} and {b:?} are {d:.2} px apart, min {min_d}");
            }
        }
    }
    let all = shi_tomasi(&gray, 160, 120, &CornerParams::default());
    let few = shi_tomasi(&gray, 160, 120, &CornerParams { max_corners: 3, ..Default::default() });
    assert_eq!(few.len(), 3);
    assert_eq!(&few[..], &all[..3], "the cap keeps the strongest, greedy order unchanged");
    let dense = shi_tomasi(&gray, 160, 120, &CornerParams { min_distance_px: 10.0, ..Default::default() });
    assert!(dense.len() > all.len(), "a smaller minimum distance admits more corners");
}

#[test]
fn quality_level_is_relative_to_the_strongest_response() {
    let sc = random_scene(160, 120, 4, 3, 30.0, 4.0, 5);
    let gray = luma(&sc.image);
    let params = CornerParams { quality_level: 0.3, min_distance_px: 0.0, max_corners: 10_000, ..Default::default() };
    let corners = shi_tomasi(&gray, 160, 120, &params);
    let max = corners[0].response;
    assert!(corners.iter().all(|c| c.response > 0.3 * max));
    // The brightness scale does not change which corners are found.
    let scaled: Vec<f32> = gray.iter().map(|v| 0.5 * v).collect();
    let corners_scaled = shi_tomasi(&scaled, 160, 120, &params);
    let pos = |cs: &[structmdc_detect::Corner]| cs.iter().map(|c| (c.x, c.y)).collect::<Vec<_>>();
    assert_eq!(pos(&corners), pos(&corners_scaled));
}

#[test]
fn flat_and_degenerate_images_give_no_corners() {
    let p = CornerParams::default();
    assert!(shi_tomasi(&vec![128.0; 64 * 48], 64, 48, &p).is_empty());
    assert!(shi_tomasi(&vec![0.0; 64 * 48], 64, 48, &p).is_empty());
    assert!(shi_tomasi(&vec![f32::NAN; 64 * 48], 64, 48, &p).is_empty());
    assert!(shi_tomasi(&[], 0, 0, &p).is_empty());
    assert!(shi_tomasi(&[1.0, 2.0], 2, 1, &p).is_empty());
    // Wrong buffer length: nothing, not a panic.
    assert!(shi_tomasi(&[1.0; 10], 64, 48, &p).is_empty());
    // A pure vertical step edge is no corner either.
    let step: Vec<f32> = (0..64 * 48).map(|i| if i % 64 < 32 { 10.0 } else { 200.0 }).collect();
    assert!(shi_tomasi(&step, 64, 48, &p).is_empty());
}
