//! Rodrigues rotations, T * R composition, and the pose network's output.

mod common;

use structmdc_models::{pose_from_params, rotation_from_axis_angle, PoseNet, PoseNetConfig};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn t(v: &[f64], shape: &[i64]) -> Tensor {
    Tensor::from_slice(v).to_kind(Kind::Float).view(shape)
}

#[test]
fn quarter_turn_about_z_maps_x_to_y() {
    let r = rotation_from_axis_angle(&t(&[0.0, 0.0, std::f64::consts::FRAC_PI_2], &[1, 3]));
    let expected = t(&[0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0], &[1, 3, 3]);
    assert!(common::max_abs_diff(&r, &expected) < 1e-6);
    // pi about x flips y and z.
    let r = rotation_from_axis_angle(&t(&[std::f64::consts::PI, 0.0, 0.0], &[1, 3]));
    assert!(common::max_abs_diff(&r, &t(&[1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0], &[1, 3, 3])) < 1e-6);
}

#[test]
fn rotations_are_orthonormal_and_continuous_across_the_small_angle_switch() {
    let _seeded = structmdc_models::seed_generator(2);
    let r = (Tensor::rand([64, 3], (Kind::Double, Device::Cpu)) - 0.5) * 6.0;
    let rot = rotation_from_axis_angle(&r);
    let eye = Tensor::eye(3, (Kind::Double, Device::Cpu)).unsqueeze(0);
    assert!(common::max_abs_diff(&rot.matmul(&rot.transpose(1, 2)), &eye) < 1e-12);
    assert!((Tensor::linalg_det(&rot) - 1.0).abs().max().double_value(&[]) < 1e-12);
    // Either side of theta = 0.01 (the Taylor switch), against the exact formula in f64.
    for theta in [0.0099999, 0.0100001, 1e-3, 1e-6] {
        let axis = [0.6, -0.8, 0.0];
        let v: Vec<f64> = axis.iter().map(|a| a * theta).collect();
        let rot = rotation_from_axis_angle(&Tensor::from_slice(&v).view([1, 3]));
        let (s, c) = (f64::sin(theta), f64::cos(theta));
        let (x, y, z) = (axis[0], axis[1], axis[2]);
        let exact = [
            c + x * x * (1.0 - c),
            x * y * (1.0 - c) - z * s,
            x * z * (1.0 - c) + y * s,
            y * x * (1.0 - c) + z * s,
            c + y * y * (1.0 - c),
            y * z * (1.0 - c) - x * s,
            z * x * (1.0 - c) - y * s,
            z * y * (1.0 - c) + x * s,
            c + z * z * (1.0 - c),
        ];
        assert!(common::max_abs_diff(&rot, &Tensor::from_slice(&exact).view([1, 3, 3])) < 1e-14, "theta {theta}");
    }
}

#[test]
fn gradient_is_finite_at_zero_rotation() {
    let r = Tensor::zeros([2, 3], (Kind::Float, Device::Cpu)).set_requires_grad(true);
    let rot = rotation_from_axis_angle(&r);
    (rot * t(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0], &[1, 3, 3])).sum(Kind::Float).backward();
    let g = r.grad();
    assert_eq!(g.isfinite().all().int64_value(&[]), 1);
    // d/dr of sum(W * (I + [r]x)) at 0: W antisymmetric part: (W21 - W12, W02 - W20, W10 - W01).
    assert!(common::max_abs_diff(&g.get(0), &t(&[8.0 - 6.0, 3.0 - 7.0, 4.0 - 2.0], &[3])) < 1e-6);
}

#[test]
fn pose_is_translation_after_rotation() {
    let v = t(&[0.0, 0.0, std::f64::consts::FRAC_PI_2, 1.0, 2.0, 3.0], &[1, 6]);
    let m = pose_from_params(&v);
    assert_eq!(m.size(), [1, 4, 4]);
    // p = (1, 0, 0, 1) -> R p + t = (0, 1, 0) + (1, 2, 3).
    let p = t(&[1.0, 0.0, 0.0, 1.0], &[1, 4, 1]);
    assert!(common::max_abs_diff(&m.matmul(&p), &t(&[1.0, 3.0, 3.0, 1.0], &[1, 4, 1])) < 1e-6);
    assert!(common::max_abs_diff(&m.select(1, 3), &t(&[0.0, 0.0, 0.0, 1.0], &[1, 4])) == 0.0);
}

#[test]
fn pose_net_outputs_small_rigid_motions() {
    common::init();
    let vs = VarStore::new(Device::Cpu);
    let net = PoseNet::new(&vs.root(), &PoseNetConfig::default());
    let _seeded = structmdc_models::seed_generator(8);
    let a = Tensor::rand([3, 3, 96, 128], (Kind::Float, Device::Cpu));
    let b = Tensor::rand([3, 3, 96, 128], (Kind::Float, Device::Cpu));
    let params = tch::no_grad(|| net.forward_params(&a, &b, false));
    assert_eq!(params.size(), [3, 6]);
    // 0.01 x the mean of a Xavier-initialised head: small.
    assert!(params.abs().max().double_value(&[]) < 0.1);
    let pose = tch::no_grad(|| net.forward_t(&a, &b, false));
    let rot = pose.narrow(1, 0, 3).narrow(2, 0, 3);
    let eye = Tensor::eye(3, (Kind::Float, Device::Cpu)).unsqueeze(0);
    assert!(common::max_abs_diff(&rot.matmul(&rot.transpose(1, 2)), &eye) < 1e-5);
    // Training mode updates batch-norm running statistics; evaluation does not.
    let before = vs.variables()["stem.bn.running_mean"].copy();
    let _ = tch::no_grad(|| net.forward_t(&a, &b, false));
    assert_eq!(common::max_abs_diff(&before, &vs.variables()["stem.bn.running_mean"]), 0.0);
    let _ = tch::no_grad(|| net.forward_t(&a, &b, true));
    assert!(common::max_abs_diff(&before, &vs.variables()["stem.bn.running_mean"]) > 0.0);
}
