//! CPU time per 640x480 frame of each detection stage (the machine is shared, so CPU time, not
//! wall time, is the number to compare):
//!
//!     cargo run --release -p structmdc-detect --example detect_timing [-- REPS]

use std::time::Instant;

use structmdc_detect::{corners, detect_features, lines, luma, scene, DetectConfig};

/// CPU time of the process so far (ms), from /proc.
fn cpu_ms() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s.rsplit_once(')').map(|(_, r)| r.split_whitespace().collect()).unwrap_or_default();
    let ticks: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0) + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    ticks * 10.0
}

fn time(name: &str, reps: usize, mut f: impl FnMut()) {
    let (t, c) = (Instant::now(), cpu_ms());
    for _ in 0..reps {
        f();
    }
    println!(
        "{name:<24} {:7.1} ms wall {:7.1} ms CPU per frame",
        t.elapsed().as_secs_f64() * 1e3 / reps as f64,
        (cpu_ms() - c) / reps as f64
    );
}

fn main() {
    let reps: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(20);
    let (w, h) = (640usize, 480usize);
    // The bench's frame: 5x4 polygons, contrast 30, noise sigma 3.
    let sc = scene::random_scene(w as u32, h as u32, 5, 4, 30.0, 3.0, 1);
    let cfg = DetectConfig::default();
    let gray = luma(&sc.image);
    time("luma", reps, || drop(std::hint::black_box(luma(&sc.image))));
    time("shi_tomasi", reps, || drop(std::hint::black_box(corners::shi_tomasi(&gray, w, h, &cfg.corners))));
    for s in &cfg.lines.scales {
        time(&format!("lsd scale {s}"), reps, || drop(std::hint::black_box(lines::lsd(&gray, w, h, *s).unwrap())));
    }
    time("detect_segments", reps, || drop(std::hint::black_box(lines::detect_segments(&gray, w, h, &cfg.lines).unwrap())));
    time("detect_features", reps, || drop(std::hint::black_box(detect_features(&sc.image, &cfg).unwrap())));
}
