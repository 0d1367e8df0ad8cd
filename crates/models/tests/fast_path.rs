//! The fast forward path (`forward`) against the reference path (`forward_reference`): equal
//! outputs to 1e-5 relative on random inputs (every variant, batch 2, sizes that halve exactly and odd
//! ones) and on the authors' parity fixtures, and the same gradients (in float64: see
//! `fast_path_gradients_equal_the_reference`).

mod common;

use structmdc_models::{import_depth, AuthorsModel, DepthCompletionModel, ImportOptions, ModelConfig, Variant};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

/// max |a - b| / max |b| (a relative error that stays meaningful where b crosses zero).
fn rel_diff(a: &Tensor, b: &Tensor) -> f64 {
    let scale = b.abs().max().double_value(&[]).max(f64::MIN_POSITIVE);
    common::max_abs_diff(a, b) / scale
}

/// max |a - b| / |b| element-wise (for depth, which is positive).
fn elementwise_rel_diff(a: &Tensor, b: &Tensor) -> f64 {
    ((a - b).abs() / b.abs()).max().double_value(&[])
}

#[test]
fn fast_path_equals_reference_on_random_inputs() {
    common::init();
    // 64x96 halves exactly down to 2x3; 61x83 and 120x164 give odd sizes at several levels (the
    // decoder's phase convolution falls back there, MDR's floor pooling drops a row).
    for (h, w) in [(64, 96), (61, 83), (120, 164)] {
        for (i, variant) in Variant::ALL.into_iter().enumerate() {
            let cfg = ModelConfig::for_variant(variant);
            let vs = VarStore::new(Device::Cpu);
            let model = {
                let _seeded = structmdc_models::seed_generator(100 + i as i64);
                DepthCompletionModel::new(&vs.root(), &cfg)
            };
            let (image, depth, validity, k) = common::inputs(variant, 2, h, w, 11 + i as i64);
            tch::no_grad(|| {
                let fe = rel_diff(&model.front_end(&image, &depth, &validity), &model.front_end_reference(&image, &depth, &validity));
                let enc = model.encode(&image, &depth, &validity, &k);
                let enc_ref = model.encode_reference(&image, &depth, &validity, &k);
                let skips = enc.skips.iter().zip(&enc_ref.skips).map(|(a, b)| rel_diff(a, b)).fold(0.0, f64::max);
                let latent = rel_diff(&enc.latent, &enc_ref.latent);
                let fast = model.forward(&image, &depth, &validity, &k);
                let reference = model.forward_reference(&image, &depth, &validity, &k);
                assert_eq!(fast.size(), [2, 1, h, w]);
                let out = elementwise_rel_diff(&fast, &reference);
                eprintln!("{variant} {h}x{w}: front end {fe:.2e}, skips {skips:.2e}, latent {latent:.2e}, depth {out:.2e} (relative)");
                assert!(fe <= 1e-5 && skips <= 1e-5 && latent <= 1e-5, "{variant} {h}x{w}: {fe} {skips} {latent}");
                assert!(out <= 1e-5, "{variant} {h}x{w}: depth differs by {out} relative");
            });
        }
    }
}

#[test]
fn fast_path_equals_reference_on_the_authors_fixtures() {
    common::init();
    let f = common::official_frame();
    let kbnet_options =
        ImportOptions { min_pool_sizes: vec![3, 5], max_pool_sizes: vec![3, 7, 9], ..ImportOptions::for_dataset("void").unwrap() };
    let cases = [
        ("structmdc_depth_model.pth", AuthorsModel::StructMdc, ImportOptions::for_dataset("void").unwrap(), "structmdc_output_depth.npy"),
        ("kbnet_depth_model.pth", AuthorsModel::Kbnet, kbnet_options, "kbnet_output_depth.npy"),
    ];
    for (file, from, options, want) in cases {
        let imported = import_depth(&common::official(file), from, &options, Device::Cpu).unwrap();
        let m = &imported.model;
        let depth_in = if from == AuthorsModel::StructMdc { &f.mesh_depth } else { &f.sparse_depth };
        let (fast, reference) =
            tch::no_grad(|| (m.forward(&f.image, depth_in, &f.validity, &f.k), m.forward_reference(&f.image, depth_in, &f.validity, &f.k)));
        let (shape, data) = common::read_npy_f32(&common::official(want));
        let want = Tensor::from_slice(&data).view(shape.as_slice());
        let rel = elementwise_rel_diff(&fast, &reference);
        let d_fast = common::max_abs_diff(&fast.view([64, 96]), &want);
        let d_ref = common::max_abs_diff(&reference.view([64, 96]), &want);
        eprintln!("{file}: fast vs reference {rel:.2e} relative; vs the authors: fast {d_fast:.2e} m, reference {d_ref:.2e} m");
        assert!(rel <= 1e-5, "{file}: fast vs reference {rel}");
        assert!(d_fast <= 1e-4 && d_ref <= 1e-4, "{file}: {d_fast} {d_ref}");
    }
}

/// Gradients of one loss w.r.t. every variable and w.r.t. the input depth, on `path`.
fn gradients(
    model: &DepthCompletionModel,
    vs: &VarStore,
    inputs: &(Tensor, Tensor, Tensor, Tensor),
    fast: bool,
) -> (Vec<(String, Tensor)>, Tensor) {
    let (image, depth, validity, k) = inputs;
    let depth = depth.detach().set_requires_grad(true);
    let out = if fast { model.forward(image, &depth, validity, k) } else { model.forward_reference(image, &depth, validity, k) };
    // A loss touching every pixel unevenly.
    let kind = out.kind();
    let weights = Tensor::arange(out.numel() as i64, (kind, Device::Cpu)).view(out.size().as_slice()).sin();
    (out * weights).sum(kind).backward();
    let mut grads: Vec<(String, Tensor)> = vs.variables().into_iter().map(|(n, v)| (n, v.grad().copy())).collect();
    grads.sort_by(|a, b| a.0.cmp(&b.0));
    for (_, v) in vs.variables() {
        let mut g = v.grad();
        let _ = g.zero_();
    }
    (grads, depth.grad().copy())
}

/// The fast path's backward against the reference's, in float64.
///
/// Why not float32: the network is piecewise linear (LeakyReLU), so its gradient jumps where a
/// pre-activation crosses 0. A network of this size has a few million pre-activations, and in
/// float32 (rounding ~1e-7 of a pre-activation's spread) a couple of them are expected to lie within
/// rounding of 0; the two paths sum in different orders, and where they put such a unit on
/// different sides of 0 its derivative is 1 in one and 0.2 in the other, which moves every upstream
/// weight gradient by ~1e-3. Measured on an AMD EPYC (AVX2, no AVX-512), P 64x96: one unit of
/// decoder block1's up_conv at 4.2e-8 (its spread 7.4e-2) sat on the wrong side of 0 in the f32
/// reference, and every gradient upstream of it was 0.9-1.4e-3 off the float64 one, while the f32
/// fast path was within 4e-6; which path flips, and whether any does, depends on the CPU's kernels.
/// In float64 (rounding ~1e-16) no unit is near enough to 0 to flip, the two paths compute the same
/// function, and their gradients agree to rounding: sums of ~1e4 products, each of the few dozen
/// layers adding ~1e-15 relative, so 1e-10 leaves five orders of margin to the rounding and is
/// still seven orders below what a wrong tap, border or phase gives (O(1)).
#[test]
fn fast_path_gradients_equal_the_reference() {
    common::init();
    for (variant, h, w) in [(Variant::P, 64, 96), (Variant::PLMR, 64, 96), (Variant::P, 61, 83), (Variant::PLMR, 61, 83)] {
        let cfg = ModelConfig::for_variant(variant);
        let mut vs = VarStore::new(Device::Cpu);
        let model = {
            let _seeded = structmdc_models::seed_generator(7);
            DepthCompletionModel::new(&vs.root(), &cfg)
        };
        vs.double();
        let (image, depth, validity, k) = common::inputs(variant, 2, h, w, 5);
        let d = |t: Tensor| t.to_kind(Kind::Double);
        let inputs = (d(image), d(depth), d(validity), d(k));
        let (g_fast, d_fast) = gradients(&model, &vs, &inputs, true);
        let (g_ref, d_ref) = gradients(&model, &vs, &inputs, false);
        let mut worst = (0.0f64, String::new());
        for ((name, a), (_, b)) in g_fast.iter().zip(&g_ref) {
            assert_eq!(a.kind(), Kind::Double, "{name} was not computed in float64");
            let r = (a - b).norm().double_value(&[]) / b.norm().double_value(&[]).max(f64::MIN_POSITIVE);
            if r > worst.0 {
                worst = (r, name.clone());
            }
        }
        // The input depth: through the sparse-to-dense pool a window of zeros has tied maxima, and
        // square and separable pools may route its gradient to different zero pixels; at pixels with
        // depth (a unique maximum wherever they win) the gradients agree.
        let valid = inputs.2.gt(0.0);
        let d_rel = rel_diff(&d_fast.masked_select(&valid), &d_ref.masked_select(&valid));
        eprintln!("{variant} {h}x{w}: weight gradients {:.2e} relative (worst {}), depth gradient {d_rel:.2e} (float64)", worst.0, worst.1);
        assert!(worst.0 <= 1e-10, "{variant} {h}x{w}: {} differs by {}", worst.1, worst.0);
        assert!(d_rel <= 1e-10, "{variant} {h}x{w}: depth gradient differs by {d_rel}");
    }
}
