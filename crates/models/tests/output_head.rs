//! The mesh-residual output head (`OutputHead::MeshResidual`): an untrained network returns the
//! mesh depth inside the mesh and the paper head's depth outside it; it learns inside (its
//! residual convolution gets a gradient although it starts at zero); and it is refused for the
//! variants without mesh depth.

mod common;

use structmdc_models::{DepthCompletionModel, ModelConfig, OutputHead, Variant};
use tch::nn::VarStore;
use tch::Device;

fn model(cfg: &ModelConfig, seed: i64) -> (VarStore, DepthCompletionModel) {
    let _seeded = structmdc_models::seed_generator(seed);
    let vs = VarStore::new(Device::Cpu);
    let m = DepthCompletionModel::new(&vs.root(), cfg);
    (vs, m)
}

#[test]
fn an_untrained_mesh_residual_head_returns_the_mesh_inside_and_the_paper_head_outside() {
    common::init();
    for variant in [Variant::PLM, Variant::PLMR] {
        let paper = ModelConfig::tiny(variant);
        let residual = ModelConfig { output_head: OutputHead::MeshResidual, ..paper.clone() };
        let ((_a, plain), (vs, refined)) = (model(&paper, 5), model(&residual, 5));
        let (image, depth, validity, k) = common::inputs(variant, 2, 48, 64, 9);
        let (p, r) = tch::no_grad(|| (plain.forward(&image, &depth, &validity, &k), refined.forward(&image, &depth, &validity, &k)));
        let inside = depth.gt(0.0);
        // Exactly the mesh inside: 2^tanh(0) = 1.
        let diff_inside = (&r - &depth).abs().masked_select(&inside).max().double_value(&[]);
        assert_eq!(diff_inside, 0.0, "{variant}: inside the mesh");
        // The same weights were drawn for everything else: the paper's output outside.
        let outside = inside.logical_not();
        assert!(outside.sum(tch::Kind::Int64).int64_value(&[]) > 0);
        let diff_outside = (&r - &p).abs().masked_select(&outside).max().double_value(&[]);
        assert_eq!(diff_outside, 0.0, "{variant}: outside the mesh");
        // The fast path and the reference agree with the residual head too.
        let reference = tch::no_grad(|| refined.forward_reference(&image, &depth, &validity, &k));
        assert!(common::max_abs_diff(&reference, &r) <= 1e-5 * 8.0, "{variant}: fast and reference paths");

        // The residual convolution starts at zero and still learns: a loss inside the mesh
        // reaches it.
        let out = refined.forward(&image, &depth, &validity, &k);
        let loss = (&out - &depth * 1.1).abs().masked_select(&inside).mean(tch::Kind::Float);
        loss.backward();
        let vars = vs.variables();
        let w = vars.iter().find(|(n, _)| n.contains("output_residual")).map(|(_, t)| t).expect("an output_residual weight");
        assert_eq!(w.abs().max().double_value(&[]), 0.0, "starts at zero");
        assert!(w.grad().abs().max().double_value(&[]) > 0.0, "{variant}: no gradient reaches the residual");
    }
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
