//! The whole structural sketch (CDT mesh + scan conversion) at 640x480, against the naive
//! locate-every-pixel rasteriser. `cargo bench -p structmdc-raster`.

use criterion::{criterion_group, criterion_main, Criterion};
use structmdc_features::{FrameFeatures, Intrinsics, LineFeature, PointFeature};
use structmdc_mesh::{build_cdt, build_mesh, MeshConfig};
use structmdc_raster::{rasterize, rasterize_by_locate, FillMode};

fn frame(points: usize, lines: usize) -> FrameFeatures {
    let (w, h) = (640u32, 480u32);
    let mut s: u64 = 0x2545F4914F6CDD1D;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    // A slanted plane: inverse depth affine in pixels.
    let z = |u: f64, v: f64| 1.0 / (0.4 + 0.0004 * (u - 320.0) + 0.0002 * (v - 240.0));
    let mut ff = FrameFeatures::new(w, h, Intrinsics::VOID);
    for _ in 0..points {
        let (u, v) = (rnd() * 639.0, rnd() * 479.0);
        ff.points.push(PointFeature::new(u, v, z(u, v)));
    }
    for _ in 0..lines {
        let (u, v) = (rnd() * 639.0, rnd() * 479.0);
        let (a, len) = (rnd() * std::f64::consts::TAU, 20.0 + rnd() * 60.0);
        let (u2, v2) = ((u + len * a.cos()).clamp(0.0, 639.0), (v + len * a.sin()).clamp(0.0, 479.0));
        ff.lines.push(LineFeature::new(PointFeature::new(u, v, z(u, v)), PointFeature::new(u2, v2, z(u2, v2))));
    }
    ff
}

fn bench(c: &mut Criterion) {
    let cfg = MeshConfig::default();
    for (name, p, l) in [("150", 100, 50), ("1500", 1000, 500)] {
        let ff = frame(p, l);
        c.bench_function(&format!("sketch_{name}_features_640x480"), |b| {
            b.iter(|| {
                let m = build_mesh(std::hint::black_box(&ff), &cfg).unwrap();
                rasterize(&m, 640, 480, FillMode::Plane)
            })
        });
        c.bench_function(&format!("naive_locate_{name}_features_640x480"), |b| {
            b.iter(|| {
                let (cdt, _) = build_cdt(std::hint::black_box(&ff), &cfg).unwrap();
                rasterize_by_locate(&cdt, 640, 480, FillMode::Plane)
            })
        });
        c.bench_function(&format!("mesh_only_{name}_features"), |b| {
            b.iter(|| build_mesh(std::hint::black_box(&ff), &cfg).unwrap())
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
