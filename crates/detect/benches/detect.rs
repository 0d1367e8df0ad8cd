//! Throughput of feature extraction on a 640x480 synthetic frame (VOID's size): corners, lines,
//! and the full extract (detection + GT sampling + budget).

use criterion::{criterion_group, criterion_main, Criterion};
use structmdc_detect::{corners, detect_features, extract_features, lines, luma, scene, DetectConfig};
use structmdc_features::{DepthMap, Intrinsics};

fn bench(c: &mut Criterion) {
    let (w, h) = (640u32, 480u32);
    let sc = scene::random_scene(w, h, 5, 4, 30.0, 3.0, 1);
    let cfg = DetectConfig::default();
    let gray = luma(&sc.image);
    // A tilted plane: inverse depth affine in the pixel coordinates.
    let depth = DepthMap::from_vec(w, h, (0..w * h).map(|i| 1.0 / (0.3 + 0.0004 * (i % w) as f32 + 0.0002 * (i / w) as f32)).collect());
    c.bench_function("shi_tomasi_640x480", |b| b.iter(|| corners::shi_tomasi(&gray, w as usize, h as usize, &cfg.corners)));
    c.bench_function("lines_640x480", |b| b.iter(|| lines::detect_segments(&gray, w as usize, h as usize, &cfg.lines).unwrap()));
    c.bench_function("detect_features_640x480", |b| b.iter(|| detect_features(&sc.image, &cfg).unwrap()));
    c.bench_function("extract_features_640x480", |b| b.iter(|| extract_features(&sc.image, &depth, &Intrinsics::VOID, &cfg).unwrap()));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
