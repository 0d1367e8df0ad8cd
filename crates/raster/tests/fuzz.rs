//! Fuzzing the structural sketch in `cargo test` (bounded cases): mesh, points-only Delaunay,
//! both fill modes, the overlay and sparse depth on random and degenerate features never panic,
//! account for every feature, and give finite depth >= 0 with mask == (depth > 0).
//! `examples/fuzz_sketch.rs` runs the same generator for 100,000+ inputs.

mod common;

use common::fuzz_gen::frame;
use proptest::prelude::*;
use structmdc_mesh::{build_mesh, build_point_delaunay, Mesh};
use structmdc_raster::{rasterize_with, sparse_depth, FillMode, RasterOptions, SparseOptions};

fn check(m: &Mesh, w: u32, h: u32) -> Result<(), TestCaseError> {
    let s = &m.stats;
    prop_assert_eq!(s.points_in, s.points_kept + s.points_dropped.total());
    prop_assert_eq!(s.lines_in, s.lines_kept + s.lines_dropped.total());
    let n = m.vertices.len() as u32;
    prop_assert!(m.triangles.iter().flatten().chain(m.constraint_edges.iter().flatten()).all(|&i| i < n));
    for mode in [FillMode::Plane, FillMode::ImageLinear] {
        for overlay_features in [false, true] {
            let md = rasterize_with(m, w, h, &RasterOptions { mode, overlay_features, ..Default::default() });
            prop_assert!(md.depth.data.iter().all(|z| z.is_finite() && *z >= 0.0));
            prop_assert_eq!(&md.mask.data, &md.depth.valid_mask());
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, ..ProptestConfig::default() })]

    #[test]
    fn sketch_is_total_on_degenerate_input(seed in any::<u64>()) {
        let (ff, cfg) = frame(seed);
        check(&build_mesh(&ff, &cfg).unwrap(), ff.width, ff.height)?;
        check(&build_point_delaunay(&ff, &cfg).unwrap(), ff.width, ff.height)?;
        let (d, m) = sparse_depth(&ff, SparseOptions { lines: true, validation: cfg });
        prop_assert!(d.data.iter().all(|z| z.is_finite() && *z >= 0.0));
        prop_assert_eq!(&m.data, &d.valid_mask());
    }
}
