//! The whole structural sketch (CDT mesh + scan conversion) at 640x480, against the naive
//! locate-every-pixel rasteriser. `cargo bench -p structmdc-raster`.

use criterion::{criterion_group, criterion_main, Criterion};
use structmdc_mesh::{build_cdt, build_mesh, MeshConfig};
use structmdc_raster::{bench_frame, rasterize, rasterize_by_locate, FillMode};

fn bench(c: &mut Criterion) {
    let cfg = MeshConfig::default();
    for (name, p, l) in [("150", 100, 50), ("1500", 1000, 500)] {
        let ff = bench_frame(p, l, 640, 480);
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
