//! Frames per second of render + VOID write at 640x480 (run with RAYON_NUM_THREADS=2 to match
//! the two-core target): `cargo bench -p structmdc-synth`.

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use structmdc_synth::{generate_with, intrinsics_for, random_sequence, render_frame, GenerateOptions, SynthConfig};

const FRAMES: usize = 8;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("synth_640x480");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.throughput(Throughput::Elements(FRAMES as u64));
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = SynthConfig { out: dir.path().to_path_buf(), sequences: 1, frames: FRAMES, ..SynthConfig::default() };
    g.bench_function("render_and_write_8_frames", |b| b.iter(|| generate_with(&cfg, &GenerateOptions { force: true }).expect("generate")));
    let spec = random_sequence(0, 0);
    let k = intrinsics_for(640, 480);
    g.throughput(Throughput::Elements(1));
    g.bench_function("render_frame", |b| b.iter(|| render_frame(&spec.scene, &spec.trajectory.pose(7.0), &k, 640, 480)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
