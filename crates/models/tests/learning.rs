//! Small end-to-end runs that learn: a tiny network fits a fixed depth map with Adam.

mod common;

use structmdc_models::{DepthCompletionModel, ModelConfig, Variant};
use tch::nn::{self, OptimizerConfig, VarStore};
use tch::{Device, Kind, Tensor};

fn fit(variant: Variant) -> (f64, f64) {
    common::init();
    let cfg = ModelConfig::tiny(variant);
    let vs = VarStore::new(Device::Cpu);
    let model = {
        let _seeded = structmdc_models::seed_generator(11);
        DepthCompletionModel::new(&vs.root(), &cfg)
    };
    let (image, depth, validity, k) = common::inputs(variant, 2, 32, 48, 4);
    // Target: a slanted plane from 1 m (top) to 3 m (bottom).
    let rows = Tensor::linspace(1.0, 3.0, 32, (Kind::Float, Device::Cpu)).view([1, 1, 32, 1]);
    let target = rows.expand([2, 1, 32, 48], false);
    let mut opt = nn::Adam::default().build(&vs, 3e-3).expect("adam");
    let mut losses = Vec::new();
    for _ in 0..30 {
        let out = model.forward(&image, &depth, &validity, &k);
        let loss = (out - &target).abs().mean(Kind::Float);
        opt.backward_step(&loss);
        losses.push(loss.double_value(&[]));
    }
    (losses[0], *losses.last().unwrap())
}

// One test, so the global libtorch seed is not shared with a concurrently running fit.
#[test]
fn tiny_networks_fit_a_plane() {
    for variant in [Variant::P, Variant::PLMR] {
        let (first, last) = fit(variant);
        eprintln!("{variant}: L1 {first:.4} -> {last:.4}");
        assert!(last < 0.6 * first, "{variant}: L1 {first} -> {last}");
    }
}
