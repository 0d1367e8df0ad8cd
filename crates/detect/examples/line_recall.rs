//! Measures line-detector precision and recall (pixels, 2 px tolerance) on random synthetic
//! scenes with exact ground truth, for several detector variants, and the time per frame.
//!
//!     cargo run --release -p structmdc-detect --example line_recall [-- FRAMES]

use std::time::Instant;

use structmdc_detect::{evaluate_lines, lines, luma, scene, LineParams, MergeParams};

fn main() {
    let frames: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(8);
    let (w, h) = (640u32, 480u32);
    let variants: Vec<(&str, LineParams)> = vec![
        ("lsd 0.8, no merge", LineParams { merge: None, ..Default::default() }),
        ("lsd 0.8, no merge, no min length", LineParams { merge: None, min_length_px: 0.0, ..Default::default() }),
        ("lsd 0.8 + merge (default)", LineParams::default()),
        ("lsd 1.0 + merge", LineParams { scales: vec![1.0], ..Default::default() }),
        ("lsd 1.0 & 0.8 + merge", LineParams { scales: vec![1.0, 0.8], ..Default::default() }),
        ("lsd 0.8 & 0.5 + merge", LineParams { scales: vec![0.8, 0.5], ..Default::default() }),
        (
            "lsd 0.8 + merge gap 12",
            LineParams { merge: Some(MergeParams { max_gap_px: 12.0, ..Default::default() }), ..Default::default() },
        ),
        ("lsd 0.8 & 0.5 + merge, min length 10", LineParams { scales: vec![0.8, 0.5], min_length_px: 10.0, ..Default::default() }),
    ];
    println!("{frames} frames {w}x{h} per setting, tolerance 2 px");
    // (cols, rows, min contrast, noise sigma): large high-contrast polygons, then small,
    // low-contrast ones (edges 15-50 px, contrast from 10 gray levels).
    for (cols, rows, contrast, noise) in [(5, 4, 25.0, 0.0), (5, 4, 25.0, 3.0), (5, 4, 25.0, 8.0), (10, 8, 10.0, 3.0), (10, 8, 10.0, 8.0)] {
        let scenes: Vec<_> = (0..frames).map(|s| scene::random_scene(w, h, cols, rows, contrast, noise, 1000 + s)).collect();
        println!("\n{cols}x{rows} polygons, min contrast {contrast}, noise sigma {noise}:");
        println!("{:<36} {:>9} {:>9} {:>9} {:>10} {:>9}", "variant", "precision", "recall", "f1", "segments", "ms/frame");
        for (name, params) in &variants {
            let (mut p, mut r, mut f, mut n, mut ms) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for sc in &scenes {
                let gray = luma(&sc.image);
                let t = Instant::now();
                let segs = lines::detect_segments(&gray, w as usize, h as usize, params).expect("valid params");
                ms += t.elapsed().as_secs_f64() * 1e3;
                let s = evaluate_lines(&segs, &sc.segments, w, h, 2.0);
                (p, r, f, n) = (p + s.precision, r + s.recall, f + s.f1, n + segs.len() as f64);
            }
            let k = frames as f64;
            println!("{:<36} {:>9.4} {:>9.4} {:>9.4} {:>10.1} {:>9.2}", name, p / k, r / k, f / k, n / k, ms / k);
        }
    }
}
