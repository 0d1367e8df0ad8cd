//! Configuration serde, validation, device parsing; front-end pooling and calibration geometry.

mod common;

use structmdc_models::{
    camera_coordinates, parameter_counts, parse_device, scale_intrinsics, ModelConfig, ModelError, PoseNetConfig, SparseToDensePool,
    Variant,
};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

#[test]
fn variant_names_round_trip_through_serde() {
    for (v, name) in [(Variant::P, "P"), (Variant::PL, "P+L"), (Variant::PLM, "P+L+M"), (Variant::PLMR, "P+L+M+R")] {
        assert_eq!(serde_json::to_string(&v).unwrap(), format!("\"{name}\""));
        assert_eq!(serde_json::from_str::<Variant>(&format!("\"{name}\"")).unwrap(), v);
        assert_eq!(name.parse::<Variant>().unwrap(), v);
        assert_eq!(v.to_string(), name);
    }
    assert!("P+M".parse::<Variant>().is_err());
    assert!(serde_json::from_str::<Variant>("\"PLMR\"").is_err());
}

#[test]
fn config_round_trips_and_validates() {
    let cfg = ModelConfig::for_variant(Variant::PLMR);
    let json = serde_json::to_string(&cfg).unwrap();
    assert_eq!(serde_json::from_str::<ModelConfig>(&json).unwrap(), cfg);
    assert!(cfg.validate().is_ok());
    assert!((cfg.output_lower_bound() - 0.1 / 1.0125).abs() < 1e-12);

    let mut bad = cfg.clone();
    bad.min_pool_sizes = vec![4];
    assert!(matches!(bad.validate(), Err(ModelError::InvalidConfig(m)) if m.contains("odd")));
    let mut bad = cfg.clone();
    bad.decoder_filters.pop();
    assert!(bad.validate().is_err());
    let mut bad = cfg.clone();
    bad.d_max = 0.05;
    assert!(bad.validate().is_err());
    // Unknown fields are refused, not silently ignored.
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["filters"] = serde_json::json!([1]);
    assert!(serde_json::from_value::<ModelConfig>(v).is_err());
    assert!(PoseNetConfig::default().validate().is_ok());
    assert!(PoseNetConfig { blocks: vec![2, 2], ..Default::default() }.validate().is_err());
}

#[test]
fn devices_parse() {
    assert_eq!(parse_device("cpu").unwrap(), Device::Cpu);
    assert_eq!(parse_device(" CPU ").unwrap(), Device::Cpu);
    assert!(matches!(parse_device("tpu"), Err(ModelError::UnknownDevice(_))));
    assert!(matches!(parse_device("cuda:x"), Err(ModelError::UnknownDevice(_))));
    if !tch::Cuda::is_available() {
        assert!(matches!(parse_device("cuda"), Err(ModelError::CudaUnavailable(_))));
    }
}

#[test]
fn parameter_counts_match_hand_counts() {
    // Counted by hand from docs/method.md §4 (bias-free convs, k*k*in*out each).
    let pose = PoseNetConfig::default();
    let p = parameter_counts(&ModelConfig::for_variant(Variant::P), &pose).unwrap();
    assert_eq!(p.front_end, 5 * 8 + 8 * 8 + 8 * 8 + 10 * 8 * 9);
    let s = parameter_counts(&ModelConfig::for_variant(Variant::PLMR), &pose).unwrap();
    let mdr = 9 * (8 + 4 * 8 + 16 * 16 + 64 * 32 + 32 * 32 + 128 * 64 + 64 * 64 * 2) + 112 * 16 + 16 * 8 + 8 * 8;
    assert_eq!(s.front_end, mdr);
    let stems = 9 * (3 * 48 + 8 * 16);
    let level = |ci: i64, cd: i64, cf: i64, oi: i64, od: i64| 9 * ci * oi + 9 * (cd + 3) * od + cd + (ci + 3 + cf) * oi;
    let enc = stems + level(48, 16, 0, 48, 16) + level(48, 16, 48, 96, 32) + level(96, 32, 96, 192, 64)
        + (level(192, 64, 192, 384, 128) - 9 * 192 * 384) // no unused level-3 image conv
        + 9 * (384 * 384 + 128 * 128);
    assert_eq!(p.encoder as i64, enc);
    assert_eq!(s.encoder, p.encoder);
    let block = |ci: i64, cs: i64, co: i64| 9 * ci * co + 9 * (co + cs) * co;
    let dec = block(512, 512, 256) + block(256, 256, 128) + block(128, 128, 128) + block(128, 64, 64) + block(64, 0, 12) + 9 * 12;
    assert_eq!(p.decoder as i64, dec);
    assert_eq!(p.depth_network, p.front_end + p.encoder + p.decoder);
    assert_eq!(p.pose_net, s.pose_net);
}

#[test]
fn pool_pyramid_takes_nearest_and_farthest_valid_depth() {
    common::init();
    let cfg = ModelConfig { min_pool_sizes: vec![3], max_pool_sizes: vec![5], ..ModelConfig::tiny(Variant::P) };
    let vs = VarStore::new(Device::Cpu);
    let pool = SparseToDensePool::new(&vs.root(), &cfg);
    // Two points: 2 m at (4, 4) and 5 m at (4, 5); everything else empty.
    let depth = Tensor::zeros([1, 1, 10, 12], (Kind::Float, Device::Cpu));
    let _ = depth.get(0).get(0).get(4).get(4).fill_(2.0);
    let _ = depth.get(0).get(0).get(4).get(5).fill_(5.0);
    let pyr = pool.pyramid(&depth);
    assert_eq!(pyr.size(), [1, 2, 10, 12]);
    let min3 = pyr.get(0).get(0);
    let max5 = pyr.get(0).get(1);
    let at = |t: &Tensor, y: i64, x: i64| t.double_value(&[y, x]);
    assert_eq!(at(&min3, 4, 4), 2.0); // both in the window: the nearer wins
    assert_eq!(at(&min3, 3, 5), 2.0);
    assert_eq!(at(&min3, 4, 6), 5.0); // only the 5 m point in the window
    assert_eq!(at(&min3, 4, 7), 0.0); // nothing valid: zero, not the flag value
    assert_eq!(at(&min3, 0, 0), 0.0);
    assert_eq!(at(&max5, 4, 3), 5.0); // the farther wins
    assert_eq!(at(&max5, 2, 2), 2.0);
    assert_eq!(at(&max5, 9, 11), 0.0);
    // Every pyramid value is 0, 2 or 5.
    let ok = pyr.eq(0.0).logical_or(&pyr.eq(2.0)).logical_or(&pyr.eq(5.0)).all().int64_value(&[]);
    assert_eq!(ok, 1);
}

#[test]
fn camera_coordinates_invert_the_intrinsics() {
    let k = Tensor::from_slice(&[2.0f32, 0.0, 1.0, 0.0, 4.0, 2.0, 0.0, 0.0, 1.0]).view([1, 3, 3]);
    let c = camera_coordinates(&k, (3, 5));
    assert_eq!(c.size(), [1, 3, 3, 5]);
    for y in 0..3 {
        for x in 0..5 {
            assert!((c.double_value(&[0, 0, y, x]) - (x as f64 - 1.0) / 2.0).abs() < 1e-6);
            assert!((c.double_value(&[0, 1, y, x]) - (y as f64 - 2.0) / 4.0).abs() < 1e-6);
            assert!((c.double_value(&[0, 2, y, x]) - 1.0).abs() < 1e-6);
        }
    }
    // Level intrinsics: fx, cx by the width ratio, fy, cy by the height ratio.
    let k = Tensor::from_slice(&[500.0f32, 0.0, 320.0, 0.0, 400.0, 240.0, 0.0, 0.0, 1.0]).view([1, 3, 3]);
    let k2 = scale_intrinsics(&k, (480, 640), (120, 80));
    let expect = Tensor::from_slice(&[62.5f32, 0.0, 40.0, 0.0, 100.0, 60.0, 0.0, 0.0, 1.0]).view([1, 3, 3]);
    assert!(common::max_abs_diff(&k2, &expect) < 1e-5);
}
