//! The mesh-residual output head (`OutputHead::MeshResidual`): an untrained network returns the
//! mesh depth inside the mesh and its outward fill beyond it; it learns (its residual convolution
//! gets a gradient although it starts at zero); it is refused for the variants without mesh depth.

mod common;

use structmdc_models::{fill_outward, DepthCompletionModel, ModelConfig, OutputHead, Variant};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn model(cfg: &ModelConfig, seed: i64) -> (VarStore, DepthCompletionModel) {
    let _seeded = structmdc_models::seed_generator(seed);
    let vs = VarStore::new(Device::Cpu);
    let m = DepthCompletionModel::new(&vs.root(), cfg);
    (vs, m)
}

#[test]
fn an_untrained_mesh_residual_head_returns_the_mesh_inside_and_its_fill_outside() {
    common::init();
    for variant in [Variant::PLM, Variant::PLMR] {
        let paper = ModelConfig::tiny(variant);
        let residual = ModelConfig { output_head: OutputHead::MeshResidual, ..paper.clone() };
        let ((_a, plain), (vs, refined)) = (model(&paper, 5), model(&residual, 5));
        let (image, depth, validity, k) = common::inputs(variant, 2, 48, 64, 9);
        let r = tch::no_grad(|| refined.forward(&image, &depth, &validity, &k));
        let inside = depth.gt(0.0);
        // Exactly the mesh inside (2^tanh(0) = 1), its fill outside.
        assert_eq!((&r - &depth).abs().masked_select(&inside).max().double_value(&[]), 0.0, "{variant}: inside the mesh");
        let outside = inside.logical_not();
        assert!(outside.sum(Kind::Int64).int64_value(&[]) > 0);
        assert_eq!((&r - fill_outward(&depth)).abs().max().double_value(&[]), 0.0, "{variant}: outside the mesh");
        // Without any mesh depth, the paper's head (the same weights were drawn for everything else).
        let none = depth.zeros_like();
        let (p0, r0) = tch::no_grad(|| (plain.forward(&image, &none, &none, &k), refined.forward(&image, &none, &none, &k)));
        assert_eq!(common::max_abs_diff(&p0, &r0), 0.0, "{variant}: no mesh");
        // The fast path and the reference agree with the residual head too.
        let reference = tch::no_grad(|| refined.forward_reference(&image, &depth, &validity, &k));
        assert!(common::max_abs_diff(&reference, &r) <= 1e-5 * 8.0, "{variant}: fast and reference paths");

        // The residual convolution starts at zero and still learns: a loss inside the mesh
        // reaches it.
        let out = refined.forward(&image, &depth, &validity, &k);
        let loss = (&out - &depth * 1.1).abs().masked_select(&inside).mean(Kind::Float);
        loss.backward();
        let vars = vs.variables();
        let w = vars.iter().find(|(n, _)| n.contains("output_residual")).map(|(_, t)| t).expect("an output_residual weight");
        assert_eq!(w.abs().max().double_value(&[]), 0.0, "starts at zero");
        assert!(w.grad().abs().max().double_value(&[]) > 0.0, "{variant}: no gradient reaches the residual");
    }
}

#[test]
fn the_outward_fill_keeps_the_depth_and_spreads_it_ring_by_ring() {
    // A 1x7 row with depth 2 at x = 1 and 4 at x = 4 (in a 3-row image: the middle row).
    let mut v = vec![0f32; 21];
    v[7 + 1] = 2.0;
    v[7 + 4] = 4.0;
    let d = Tensor::from_slice(&v).view([1, 1, 3, 7]);
    let f = fill_outward(&d);
    let row: Vec<f32> = Vec::try_from(f.narrow(2, 1, 1).flatten(0, -1)).unwrap();
    // Pass 1: x = 0, 2 take 2 (their one filled neighbour), x = 3, 5 take 4; pass 2: x = 6 takes
    // 4. The filled pixels keep their depth.
    assert_eq!(row, [2.0, 2.0, 2.0, 4.0, 4.0, 4.0, 4.0]);
    // The rows above and below get means of depths between the two.
    assert!(Vec::<f32>::try_from(f.flatten(0, -1)).unwrap().iter().all(|&z| (2.0..=4.0).contains(&z)));
    assert_eq!(f.min().double_value(&[]), 2.0);
    // Nothing to spread: zeros stay.
    assert_eq!(fill_outward(&d.zeros_like()).abs().max().double_value(&[]), 0.0);
}

#[test]
fn the_mesh_residual_head_needs_mesh_depth_and_is_left_out_of_config_json_when_unused() {
    let cfg = ModelConfig { output_head: OutputHead::MeshResidual, ..ModelConfig::tiny(Variant::P) };
    let err = cfg.validate().unwrap_err().to_string();
    assert!(err.contains("mesh-residual") && err.contains("P"), "{err}");
    let paper = serde_json::to_string(&ModelConfig::tiny(Variant::PLMR)).unwrap();
    assert!(!paper.contains("output_head"), "{paper}");
    let residual = ModelConfig { output_head: OutputHead::MeshResidual, ..ModelConfig::tiny(Variant::PLMR) };
    let json = serde_json::to_string(&residual).unwrap();
    assert!(json.contains(r#""output_head":"mesh-residual""#), "{json}");
    assert_eq!(serde_json::from_str::<ModelConfig>(&json).unwrap(), residual);
}
