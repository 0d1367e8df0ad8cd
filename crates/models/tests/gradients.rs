//! One backward pass reaches every variable of the depth network (all variants) and the pose net.

mod common;

use structmdc_models::{DepthCompletionModel, ModelConfig, PoseNet, PoseNetConfig, Variant};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

/// Names of variables whose gradient is undefined, non-finite, or exactly zero.
fn bad_grads(vs: &VarStore) -> (Vec<String>, Vec<String>) {
    let mut undefined_or_nan = Vec::new();
    let mut zero = Vec::new();
    for (name, v) in vs.variables() {
        if !v.requires_grad() {
            continue; // batch-norm running statistics
        }
        let g = v.grad();
        if !g.defined() {
            undefined_or_nan.push(format!("{name} (undefined)"));
            continue;
        }
        if g.isfinite().all().int64_value(&[]) != 1 {
            undefined_or_nan.push(format!("{name} (non-finite)"));
        } else if g.norm().double_value(&[]) == 0.0 {
            zero.push(name);
        }
    }
    undefined_or_nan.sort();
    zero.sort();
    (undefined_or_nan, zero)
}

#[test]
fn gradients_reach_every_depth_network_variable() {
    common::init();
    for variant in [Variant::P, Variant::PLMR] {
        let cfg = ModelConfig::for_variant(variant);
        let vs = VarStore::new(Device::Cpu);
        let model = DepthCompletionModel::new(&vs.root(), &cfg);
        let (image, depth, validity, k) = common::inputs(variant, 1, 64, 96, 3);
        // A loss that depends on every output pixel.
        let out = model.forward(&image, &depth, &validity, &k);
        let target = Tensor::ones_like(&out) * 2.0;
        (out - target).abs().mean(Kind::Float).backward();
        let (bad, zero) = bad_grads(&vs);
        assert!(bad.is_empty(), "{variant}: {bad:?}");
        assert!(zero.is_empty(), "{variant}: exactly zero gradients: {zero:?}");
        assert!(vs.variables().len() > 30);
    }
}

#[test]
fn gradients_reach_every_pose_net_variable() {
    common::init();
    let vs = VarStore::new(Device::Cpu);
    let net = PoseNet::new(&vs.root(), &PoseNetConfig::default());
    let _seeded = structmdc_models::seed_generator(5);
    let a = Tensor::rand([2, 3, 64, 96], (Kind::Float, Device::Cpu));
    let b = Tensor::rand([2, 3, 64, 96], (Kind::Float, Device::Cpu));
    let pose = net.forward_t(&a, &b, true);
    assert_eq!(pose.size(), [2, 4, 4]);
    // Touch rotation and translation entries.
    (pose.narrow(1, 0, 3) * Tensor::rand([2, 3, 4], (Kind::Float, Device::Cpu))).sum(Kind::Float).backward();
    let (bad, zero) = bad_grads(&vs);
    assert!(bad.is_empty(), "{bad:?}");
    assert!(zero.is_empty(), "exactly zero gradients: {zero:?}");
}
