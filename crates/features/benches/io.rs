//! Throughput of the per-frame files the prepare step and the training loader touch most:
//! 640x480 depth PNG, RGB PNG and features JSON.

use criterion::{criterion_group, criterion_main, Criterion};
use structmdc_features::*;

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (640, 480);
    let mut depth = DepthMap::zeros(w, h);
    for (i, z) in depth.data.iter_mut().enumerate() {
        *z = 0.5 + ((i * 2654435761) % 1000) as f32 * 0.004;
    }
    let rgb = RgbImage::from_fn(w, h, |x, y| image::Rgb([x as u8, y as u8, (x ^ y) as u8]));
    let mut frame = FrameFeatures::new(w, h, Intrinsics::VOID);
    for i in 0..1500 {
        frame.points.push(PointFeature::new((i % 640) as f64 + 0.25, (i / 4) as f64 * 0.3, 1.0 + i as f64 * 1e-3));
    }
    let (dp, rp, jp) = (dir.path().join("d.png"), dir.path().join("i.png"), dir.path().join("f.json"));
    c.bench_function("write_depth_png 640x480", |b| b.iter(|| write_depth_png(&dp, &depth).unwrap()));
    c.bench_function("read_depth_png 640x480", |b| b.iter(|| read_depth_png(&dp).unwrap()));
    c.bench_function("write_rgb 640x480", |b| b.iter(|| write_rgb(&rp, &rgb).unwrap()));
    c.bench_function("read_rgb 640x480", |b| b.iter(|| read_rgb(&rp).unwrap()));
    c.bench_function("write_features_json 1500 points", |b| b.iter(|| write_features_json(&jp, &frame).unwrap()));
    c.bench_function("read_features_json 1500 points", |b| b.iter(|| read_features_json(&jp).unwrap()));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
