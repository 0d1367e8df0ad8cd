//! PLAD's mesh variants take the release's own mesh (the prepared `mesh_depth/`), with the authors'
//! pixel removal as augmentation, instead of a CDT of the features.

mod common;

use structmdc_features::FileKind;
use structmdc_features::{write_depth_png, DepthMap};
use structmdc_infer::InputSpec;
use structmdc_models::Variant;
use structmdc_train::data::{load_sample, load_val_frame, PreparedData};
use structmdc_train::AugmentConfig;

#[test]
fn plad_mesh_variants_read_the_release_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let root = common::prepared(dir.path(), 1, 6, 64, 48);
    // Mark the layout as PLAD's and give every frame a recognisable "release" mesh: 3 m inside a box.
    let manifest = root.join("manifest.json");
    let mut m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    let cdt = PreparedData::open(&root).unwrap();
    assert!(!cdt.release_mesh);
    m["dataset"] = "plad".into();
    std::fs::write(&manifest, serde_json::to_string(&m).unwrap()).unwrap();
    let data = PreparedData::open(&root).unwrap();
    assert!(data.release_mesh);
    let mut mesh = DepthMap::zeros(64, 48);
    for y in 10..40 {
        for x in 8..56 {
            mesh.set(x, y, 3.0);
        }
    }
    for f in data.test_frames.iter().chain(data.triplets.iter().map(|t| &t.target)) {
        write_depth_png(f.path(&data.root, FileKind::MeshDepth), &mesh).unwrap();
    }

    let spec = InputSpec::for_variant(Variant::PLMR);
    let v = load_val_frame(&data, &data.test_frames[0], &spec).unwrap();
    assert_eq!(v.input.input_depth, mesh.data, "validation must see the release's mesh");
    // Training: no removal -> the mesh itself (the full-frame crop); with removal -> a subset of its pixels.
    let t = &data.triplets[0];
    let keep = AugmentConfig { random_crop: false, feature_removal_probability: 0.0, ..AugmentConfig::default() };
    let s = load_sample(&data, t, [48, 64], &spec, &keep, false, &mut structmdc_support::rng_for(&[1])).unwrap();
    assert_eq!(s.input_depth, mesh.data);
    assert_eq!(s.features_removed, 0);
    let remove = AugmentConfig { feature_removal_probability: 1.0, feature_removal_fraction: [0.5, 0.5], ..keep };
    let r = load_sample(&data, t, [48, 64], &spec, &remove, false, &mut structmdc_support::rng_for(&[1])).unwrap();
    let n = |d: &[f32]| d.iter().filter(|&&z| z > 0.0).count();
    let (all, kept) = (n(&mesh.data), n(&r.input_depth));
    assert!(kept < all && kept > all / 3, "{kept} of {all} mesh pixels kept");
    assert!(r.input_depth.iter().zip(&mesh.data).all(|(a, b)| *a == 0.0 || a == b));
    assert_eq!(r.sparse_validity, s.sparse_validity, "the loss target does not change with the removal");
    // The point variants still read the features.
    let p = load_val_frame(&data, &data.test_frames[0], &InputSpec::for_variant(Variant::P)).unwrap();
    assert_ne!(p.input.input_depth, mesh.data);
}
