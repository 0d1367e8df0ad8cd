//! Rough per-stage timings of one 640x480 frame (for tuning; the criterion bench is the number
//! to report): `cargo run -p structmdc-synth --release --example timing`.

use std::time::Instant;

use structmdc_synth::{intrinsics_for, random_sequence, render_frame, rng_for, vio_points};

/// CPU time of the process so far (ns), from /proc (timings here are on a shared machine).
fn cpu_ns() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s.rsplit_once(')').map(|(_, r)| r.split_whitespace().collect()).unwrap_or_default();
    let ticks: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0) + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    ticks * 1e7
}

fn main() {
    let spec = random_sequence(0, 0);
    let k = intrinsics_for(640, 480);
    let pose = spec.trajectory.pose(7.0);
    let reps = 5;
    // `timing profile N`: only N renders (for `perf record`).
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("profile") {
        let n: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(10);
        let c = cpu_ns();
        for _ in 0..n {
            std::hint::black_box(render_frame(&spec.scene, &pose, &k, 640, 480));
        }
        println!("render_frame: {:.1} ms CPU", (cpu_ns() - c) / 1e6 / n as f64);
        return;
    }
    // `timing digest`: a hash of a few rendered frames (colour, depth, surface ids, lines,
    // corners), to check that a speed-up leaves the output bit-identical.
    if args.get(1).map(String::as_str) == Some("digest") {
        use std::hash::{Hash, Hasher};
        for seq in 0..3u64 {
            let spec = random_sequence(seq, seq);
            let mut h = std::collections::hash_map::DefaultHasher::new();
            for frame in [0.0, 13.0, 31.0] {
                let f = render_frame(&spec.scene, &spec.trajectory.pose(frame), &k, 320, 240);
                f.rgb.as_raw().hash(&mut h);
                f.depth.data.iter().for_each(|z| z.to_bits().hash(&mut h));
                f.surface.hash(&mut h);
                for l in f
                    .lines
                    .iter()
                    .flat_map(|l| [l.x_s, l.y_s, l.z_s, l.x_e, l.y_e, l.z_e])
                    .chain(f.corners.iter().flat_map(|p| [p.x, p.y, p.z]))
                {
                    l.to_bits().hash(&mut h);
                }
            }
            println!("sequence {seq}: {:016x}", h.finish());
        }
        return;
    }
    // `timing generate N`: render + write N frames at 640x480 (what the 10 frames/s target is about).
    if args.get(1).map(String::as_str) == Some("generate") {
        let n: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(16);
        let dir = std::env::temp_dir().join(format!("synth_timing_{}", std::process::id()));
        let cfg = structmdc_synth::SynthConfig { out: dir.clone(), sequences: 1, frames: n, ..Default::default() };
        let (t, c) = (Instant::now(), cpu_ns());
        let report = structmdc_synth::generate(&cfg).expect("generate");
        let (wall, cpu) = (t.elapsed().as_secs_f64(), (cpu_ns() - c) / 1e9);
        println!(
            "generate {n} frames: {:.2} frames/s wall, {:.1} ms CPU/frame, {:.2} frames/s per 2 cores of CPU",
            report.frames_written as f64 / wall,
            cpu * 1e3 / n as f64,
            2.0 * n as f64 / cpu
        );
        let _ = std::fs::remove_dir_all(&dir);
        return;
    }
    let t = Instant::now();
    let c = cpu_ns();
    let mut f = None;
    for _ in 0..reps {
        f = Some(render_frame(&spec.scene, &pose, &k, 640, 480));
    }
    println!(
        "render_frame: {:.1} ms wall, {:.1} ms CPU",
        t.elapsed().as_secs_f64() * 1e3 / reps as f64,
        (cpu_ns() - c) / 1e6 / reps as f64
    );
    let mut scene = spec.scene.clone();
    scene.light.shadows = false;
    let c = cpu_ns();
    for _ in 0..reps {
        render_frame(&scene, &pose, &k, 640, 480);
    }
    println!("render_frame without shadows: {:.1} ms CPU", (cpu_ns() - c) / 1e6 / reps as f64);
    let f = f.unwrap();
    println!(
        "lines {} corners {} supersampled {:.1} %",
        f.lines.len(),
        f.corners.len(),
        100.0 * f.supersampled_pixels as f64 / (640.0 * 480.0)
    );
    let t = Instant::now();
    let mut rng = rng_for(&[1]);
    for _ in 0..reps {
        vio_points(&f, 150, &mut rng);
    }
    println!("vio_points: {:.1} ms", t.elapsed().as_secs_f64() * 1e3 / reps as f64);
    let t = Instant::now();
    for _ in 0..reps {
        render_frame(&spec.scene, &pose, &k, 32, 24);
    }
    println!("render_frame at 32x24 (lines dominate): {:.1} ms", t.elapsed().as_secs_f64() * 1e3 / reps as f64);
    // Texture and trace costs per million evaluations.
    let n = 1_000_000;
    for (i, m) in spec.scene.materials.iter().enumerate().take(8) {
        let t = Instant::now();
        let mut acc = 0.0f32;
        for j in 0..n {
            acc += m.albedo(glam::DVec2::new(j as f64 * 1e-3, 0.37 + j as f64 * 1e-6)).x;
        }
        println!(
            "material {i} ({}): {:.1} ns/albedo ({acc})",
            format!("{:?}", m.texture).split_whitespace().next().unwrap_or(""),
            t.elapsed().as_secs_f64() * 1e9 / n as f64
        );
    }
    let eye = pose.camera_to_world.w_axis.truncate();
    let t = Instant::now();
    let mut hits = 0usize;
    for j in 0..n {
        let a = j as f64 / n as f64;
        let d = pose.camera_to_world.transform_vector3(glam::DVec3::new(a - 0.5, (a * 37.0).fract() - 0.5, 1.0));
        hits += spec.scene.trace(eye, d).map_or(0, |h| h.primitive as usize);
    }
    println!("{} primitives: {:.1} ns/trace ({hits})", spec.scene.primitives.len(), t.elapsed().as_secs_f64() * 1e9 / n as f64);
}

#[allow(dead_code)]
fn micro() {}
