//! Every level's shape and channel count against docs/method.md §4, at the paper's crop sizes and an odd size.

mod common;

use structmdc_models::{downsampled, DepthCompletionModel, ModelConfig, Variant};
use tch::nn::VarStore;
use tch::{Device, Tensor};

/// Runs one forward (no grad) and checks skips, latent, decoder blocks and the output range.
fn check_shapes(variant: Variant, b: i64, h: i64, w: i64) {
    common::init();
    let cfg = ModelConfig::for_variant(variant);
    let vs = VarStore::new(Device::Cpu);
    let model = DepthCompletionModel::new(&vs.root(), &cfg);
    let (image, depth, validity, k) = common::inputs(variant, b, h, w, 7);
    tch::no_grad(|| {
        let front = model.front_end(&image, &depth, &validity);
        assert_eq!(front.size(), [b, 8, h, w], "{variant} front end");

        let enc = model.encode(&image, &depth, &validity, &k);
        let skip_channels = [64, 128, 256, 512];
        assert_eq!(enc.skips.len(), 4);
        for (l, s) in enc.skips.iter().enumerate() {
            let f = (l + 1) as u32;
            assert_eq!(s.size(), [b, skip_channels[l], downsampled(h, f), downsampled(w, f)], "{variant} skip at 1/{}", 1 << f);
        }
        assert_eq!(enc.latent.size(), [b, 384 + 128, downsampled(h, 5), downsampled(w, 5)], "{variant} latent");

        let outs = model.decode_all(&enc, (h, w));
        let dec_channels = [256, 128, 128, 64, 12];
        for (i, o) in outs[..5].iter().enumerate() {
            let f = 4 - i as u32;
            assert_eq!(o.size(), [b, dec_channels[i], downsampled(h, f), downsampled(w, f)], "{variant} decoder block {i}");
        }
        let logits = &outs[5];
        assert_eq!(logits.size(), [b, 1, h, w]);

        let out = model.depth_from_logits(logits);
        if h * w < 200 * 200 {
            // `forward` is front end + encoder + decoder + head (checked where it is cheap). It runs
            // the fast decoder, `decode_all` the reference one: equal up to float32 rounding, so
            // within the fast path's own bound (1e-5 relative, tests/fast_path.rs), not to the bit.
            let direct = model.forward(&image, &depth, &validity, &k);
            assert_eq!(direct.size(), [b, 1, h, w]);
            let rel = ((&direct - &out).abs() / out.abs()).max().double_value(&[]);
            assert!(rel <= 1e-5, "{variant}: forward and its stages differ by {rel} relative");
        }
        let (lo, hi) = (out.min().double_value(&[]), out.max().double_value(&[]));
        // The head d_min / (s + d_min/d_max) spans (d_min d_max / (d_max + d_min), d_max).
        assert!(lo > cfg.output_lower_bound() && hi < cfg.d_max, "{variant}: output range [{lo}, {hi}]");
        // At initialisation s is near 0.5, so in practice the output also stays inside (d_min, d_max).
        assert!(lo > cfg.d_min, "{variant}: min {lo}");
        assert_eq!(out.isfinite().all().int64_value(&[]), 1);
    });
}

#[test]
fn shapes_at_448x608() {
    check_shapes(Variant::P, 1, 448, 608);
    check_shapes(Variant::PLMR, 1, 448, 608);
}

#[test]
fn shapes_at_480x640() {
    check_shapes(Variant::PLM, 1, 480, 640);
    check_shapes(Variant::PLMR, 1, 480, 640);
}

#[test]
fn shapes_at_odd_size_all_variants() {
    // 120x164 halves to 60x82, 30x41, 15x21, 8x11, 4x6: odd sizes at three levels.
    for v in Variant::ALL {
        check_shapes(v, 2, 120, 164);
    }
    // Odd input rows and columns: MDR's floor pooling drops a row, upsampling restores it.
    check_shapes(Variant::PLMR, 1, 67, 93);
    check_shapes(Variant::P, 1, 67, 93);
}

#[test]
fn try_forward_rejects_bad_inputs() {
    common::init();
    let cfg = ModelConfig::tiny(Variant::P);
    let vs = VarStore::new(Device::Cpu);
    let model = DepthCompletionModel::new(&vs.root(), &cfg);
    let (image, depth, validity, k) = common::inputs(Variant::P, 1, 32, 48, 1);
    assert!(model.try_forward(&image, &depth, &validity, &k).is_ok());
    let wrong_depth = Tensor::zeros([1, 1, 32, 40], (tch::Kind::Float, Device::Cpu));
    let e = model.try_forward(&image, &wrong_depth, &validity, &k).unwrap_err().to_string();
    assert!(e.contains("depth") && e.contains("[1,1,32,48]"), "{e}");
    let wrong_k = Tensor::eye(3, (tch::Kind::Float, Device::Cpu));
    assert!(model.try_forward(&image, &depth, &validity, &wrong_k).unwrap_err().to_string().contains("intrinsics"));
    let double = image.to_kind(tch::Kind::Double);
    assert!(model.try_forward(&double, &depth, &validity, &k).is_err());
    let tiny = Tensor::zeros([1, 3, 4, 4], (tch::Kind::Float, Device::Cpu));
    assert!(model.try_forward(&tiny, &depth, &validity, &k).is_err());
}
