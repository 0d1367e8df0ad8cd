//! Same start on every device: `init_on_cpu` draws the weights on the CPU under the seeded
//! generator and then moves the stores. Without a GPU the move is to the CPU itself; what is
//! checked is that the weights are those of a direct CPU initialisation, bit for bit, that the
//! stores sit on the requested device, and that the networks built inside compute with them.

mod common;

use structmdc_models::{init_on_cpu, seed_generator, DepthCompletionModel, ModelConfig, PoseNet, PoseNetConfig, Variant};
use tch::nn::VarStore;
use tch::{Device, Tensor};

fn assert_same_weights(a: &VarStore, b: &VarStore) {
    let (a, b) = (a.variables(), b.variables());
    assert_eq!(a.len(), b.len());
    for (name, t) in &a {
        let u = &b[name];
        assert_eq!((t.kind(), t.size()), (u.kind(), u.size()), "{name}");
        assert!(t.equal(u), "{name} differs");
    }
}

#[test]
fn initialising_on_the_cpu_then_moving_gives_the_weights_of_a_direct_cpu_initialisation() {
    common::init();
    let (model_cfg, pose_cfg) = (ModelConfig::tiny(Variant::PLMR), PoseNetConfig::tiny());
    let seed = 41;
    let device = Device::Cpu;
    let ([model_vs, pose_vs], (model, _pose)) = init_on_cpu::<2, _>(seed, device, |[m, p]| {
        (DepthCompletionModel::try_new(&m.root(), &model_cfg).unwrap(), PoseNet::new(&p.root(), &pose_cfg))
    });
    assert_eq!((model_vs.device(), pose_vs.device()), (device, device));

    // The direct way, as Trainer::new drew them before: both stores under one seeding, depth
    // network first.
    let (direct_vs, direct_pose_vs, direct_model) = {
        let _seeded = seed_generator(seed);
        let vs = VarStore::new(Device::Cpu);
        let model = DepthCompletionModel::try_new(&vs.root(), &model_cfg).unwrap();
        let pose_vs = VarStore::new(Device::Cpu);
        let _ = PoseNet::new(&pose_vs.root(), &pose_cfg);
        (vs, pose_vs, model)
    };
    assert_same_weights(&model_vs, &direct_vs);
    assert_same_weights(&pose_vs, &direct_pose_vs);
    // Not a constant initialisation: another seed draws other weights.
    let ([other_vs], _) = init_on_cpu::<1, _>(seed + 1, device, |[m]| DepthCompletionModel::try_new(&m.root(), &model_cfg).unwrap());
    assert!(model_vs.variables().iter().any(|(name, t)| !t.equal(&other_vs.variables()[name])));

    // The networks built inside compute with the stores' (moved) variables.
    let (image, depth, validity, k) = common::inputs(Variant::PLMR, 2, 24, 32, 5);
    let out: Tensor = tch::no_grad(|| model.forward(&image, &depth, &validity, &k));
    assert!(out.equal(&tch::no_grad(|| direct_model.forward(&image, &depth, &validity, &k))));
}
