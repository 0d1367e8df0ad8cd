//! Same start on every device: a run's starting weights are drawn on the CPU and moved to its
//! device (`init_networks`), so a CUDA run and a CPU run with one seed start from the same
//! weights. Without a GPU the run's device is the CPU: what is checked is that the trainer starts
//! from exactly the weights `init_networks` gives, that those are a direct CPU initialisation's
//! under the seed, and that the stores sit on the run's device.

mod common;

use structmdc_models::{seed_generator, DepthCompletionModel, PoseNet};
use structmdc_train::{init_networks, Networks, Trainer};
use tch::nn::VarStore;
use tch::Device;

fn assert_same_weights(what: &str, a: &VarStore, b: &VarStore) {
    let (a, b) = (a.variables(), b.variables());
    assert_eq!(a.len(), b.len(), "{what}");
    for (name, t) in &a {
        assert!(t.equal(&b[name]), "{what}: {name} differs");
    }
}

#[test]
fn a_run_starts_from_the_weights_drawn_on_the_cpu() {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 4, 96, 64);
    let cfg = common::tiny_config(&data, &dir.path().join("run"), 1, [48, 64]);
    let trainer = Trainer::new(&cfg).unwrap();
    assert_eq!((trainer.device, trainer.model_vs.device(), trainer.pose_vs.device()), (Device::Cpu, Device::Cpu, Device::Cpu));

    let Networks { model_vs, pose_vs, .. } = init_networks(&cfg, Device::Cpu).unwrap();
    assert_same_weights("depth network, trainer vs init_networks", &trainer.model_vs, &model_vs);
    assert_same_weights("pose network, trainer vs init_networks", &trainer.pose_vs, &pose_vs);

    let (direct_vs, direct_pose_vs) = {
        let _seeded = seed_generator(cfg.seed as i64);
        let vs = VarStore::new(Device::Cpu);
        let _ = DepthCompletionModel::try_new(&vs.root(), &cfg.model_config()).unwrap();
        let pose_vs = VarStore::new(Device::Cpu);
        let _ = PoseNet::new(&pose_vs.root(), &cfg.pose_net_config());
        (vs, pose_vs)
    };
    assert_same_weights("depth network, trainer vs a direct CPU initialisation", &trainer.model_vs, &direct_vs);
    assert_same_weights("pose network, trainer vs a direct CPU initialisation", &trainer.pose_vs, &direct_pose_vs);
}
