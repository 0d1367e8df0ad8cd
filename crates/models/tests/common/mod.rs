#![allow(dead_code)]
use tch::{Device, Kind, Tensor};
use structmdc_models::Variant;

/// libtorch intra-op threads for tests: the machine is shared.
pub fn init() {
    tch::set_num_threads(2);
}

/// Deterministic inputs of the right kind for `variant` (batch `b`, size h x w).
pub fn inputs(variant: Variant, b: i64, h: i64, w: i64, seed: i64) -> (Tensor, Tensor, Tensor, Tensor) {
    tch::manual_seed(seed);
    let opts = (Kind::Float, Device::Cpu);
    let image = Tensor::rand([b, 3, h, w], opts);
    let values = Tensor::rand([b, 1, h, w], opts) * 4.0 + 0.5;
    let validity = if variant.uses_mesh_depth() {
        // A filled "hull" with a zero border, like mesh depth.
        let m = Tensor::zeros([b, 1, h, w], opts);
        let _ = m.narrow(2, h / 6, h - 2 * (h / 6)).narrow(3, w / 6, w - 2 * (w / 6)).fill_(1.0);
        m
    } else {
        Tensor::rand([b, 1, h, w], opts).lt(0.02).to_kind(Kind::Float)
    };
    let depth = values * &validity;
    let k = Tensor::from_slice(&[
        514.638f32 * w as f32 / 640.0, 0.0, w as f32 / 2.0,
        0.0, 518.858 * h as f32 / 480.0, h as f32 / 2.0,
        0.0, 0.0, 1.0,
    ])
    .view([1, 3, 3])
    .repeat([b, 1, 1]);
    (image, depth, validity, k)
}

pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}
