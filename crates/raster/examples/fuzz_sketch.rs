//! The long fuzz run of the structural sketch: `N` (default 100,000) random and degenerate inputs
//! from `tests/common/fuzz_gen.rs` through mesh, points-only Delaunay, both fill modes with and
//! without the overlay, and sparse depth; counts panics (caught per input) and broken invariants.
//! `cargo run --release -p structmdc-raster --example fuzz_sketch -- 100000 [first_seed]`

#[path = "../tests/common/fuzz_gen.rs"]
mod fuzz_gen;

use std::time::Instant;

use structmdc_mesh::{build_mesh, build_point_delaunay, Mesh};
use structmdc_raster::{rasterize_with, sparse_depth, FillMode, RasterOptions, SparseOptions};

fn ok(m: &Mesh, w: u32, h: u32) -> bool {
    let s = &m.stats;
    let n = m.vertices.len() as u32;
    let mut good = s.points_in == s.points_kept + s.points_dropped.total()
        && s.lines_in == s.lines_kept + s.lines_dropped.total()
        && m.triangles.iter().flatten().chain(m.constraint_edges.iter().flatten()).all(|&i| i < n);
    for mode in [FillMode::Plane, FillMode::ImageLinear] {
        for overlay_features in [false, true] {
            let md = rasterize_with(m, w, h, &RasterOptions { mode, overlay_features, ..Default::default() });
            good &= md.depth.data.iter().all(|z| z.is_finite() && *z >= 0.0) && md.mask.data == md.depth.valid_mask();
        }
    }
    good
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let first: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let t = Instant::now();
    let (mut panics, mut broken, mut errors, mut skipped) = (Vec::new(), Vec::new(), 0u64, 0u64);
    for seed in first..first + n {
        let r = std::panic::catch_unwind(|| {
            let (ff, cfg) = fuzz_gen::frame(seed);
            let mut good = true;
            let mut errs = 0;
            let mut skip = 0;
            for m in [build_mesh(&ff, &cfg), build_point_delaunay(&ff, &cfg)] {
                match m {
                    Ok(m) => {
                        skip += m.stats.constraints_skipped;
                        good &= ok(&m, ff.width, ff.height);
                    }
                    Err(_) => errs += 1,
                }
            }
            let (d, m) = sparse_depth(&ff, SparseOptions { lines: true, validation: cfg });
            good &= d.data.iter().all(|z| z.is_finite() && *z >= 0.0) && m.data == d.valid_mask();
            (good, errs, skip)
        });
        match r {
            Ok((good, e, s)) => {
                errors += e;
                skipped += s as u64;
                if !good {
                    broken.push(seed);
                }
            }
            Err(_) => panics.push(seed),
        }
    }
    println!(
        "{n} inputs (seeds {first}..{}) in {:.1} s: {} panics {:?}, {} broken invariants {:?}, {errors} mesh errors, {skipped} constraint pieces skipped",
        first + n,
        t.elapsed().as_secs_f64(),
        panics.len(),
        &panics[..panics.len().min(10)],
        broken.len(),
        &broken[..broken.len().min(10)],
    );
    if !panics.is_empty() || !broken.is_empty() {
        std::process::exit(1);
    }
}
