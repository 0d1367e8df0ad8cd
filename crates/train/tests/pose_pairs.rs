//! `pose_pairs` (issue 17): `joint` runs the pose network once on both neighbour pairs, so its batch
//! norm normalises over 2B samples; `separate` runs it once per pair, as the authors do. Checked
//! through the batch-norm running statistics a training step leaves behind, against a copy of the
//! pose network run by hand the way each mode promises.

mod common;

use std::time::Instant;

use structmdc_models::PoseNet;
use structmdc_train::loader::build_batch;
use structmdc_train::{PosePairs, Trainer};
use tch::nn::VarStore;
use tch::{Device, Tensor};

/// Named tensors, sorted by name.
type Named = Vec<(String, Tensor)>;

/// Every batch-norm running statistic of a pose-net var store, by name.
fn running_stats(vs: &VarStore) -> Named {
    let mut v: Named = vs.variables().into_iter().filter(|(name, _)| name.contains("running_")).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(v.len() >= 4, "the pose net has batch norm: {:?}", v.iter().map(|x| &x.0).collect::<Vec<_>>());
    v
}

/// The running statistics after one training step in `mode`, and those of a copy of the initial
/// pose net that ran `by_hand` on the same batch.
fn after_one_step(mode: PosePairs, by_hand: impl Fn(&PoseNet, &Tensor, &Tensor, &Tensor)) -> (Named, Named) {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 6, 96, 64);
    let mut cfg = common::tiny_config(&data, &dir.path().join("run"), 1, [48, 64]);
    cfg.pose_pairs = mode;
    let mut trainer = Trainer::new(&cfg).unwrap();
    let mut reference_vs = VarStore::new(Device::Cpu);
    let reference = PoseNet::new(&reference_vs.root(), &cfg.pose_net_config());
    reference_vs.copy(&trainer.pose_vs).unwrap();

    let batch = build_batch(&trainer.loader_spec(), 0).unwrap();
    let t = batch.to_tensors(Device::Cpu, tch::Kind::Float);
    tch::no_grad(|| by_hand(&reference, &t.image, &t.image_prev, &t.image_next));
    trainer.train_step(&batch, Instant::now()).unwrap();
    (running_stats(&trainer.pose_vs), running_stats(&reference_vs))
}

fn assert_same(got: &[(String, Tensor)], want: &[(String, Tensor)]) {
    for ((name, a), (_, b)) in got.iter().zip(want) {
        assert!(a.allclose(b, 1e-5, 1e-6, false), "{name}: the step's statistics are not the promised passes'");
    }
}

#[test]
fn joint_pairs_normalise_over_both_neighbours_and_separate_over_each() {
    let default_cfg = common::tiny_config(std::path::Path::new("d"), std::path::Path::new("o"), 1, [48, 64]);
    assert_eq!(default_cfg.pose_pairs, PosePairs::Joint, "joint is the default");

    let (joint, joint_want) = after_one_step(PosePairs::Joint, |net, image, prev, next| {
        let _ = net.forward_t(&Tensor::cat(&[image, image], 0), &Tensor::cat(&[prev, next], 0), true);
    });
    assert_same(&joint, &joint_want);

    let (separate, separate_want) = after_one_step(PosePairs::Separate, |net, image, prev, next| {
        let _ = net.forward_t(image, prev, true);
        let _ = net.forward_t(image, next, true);
    });
    assert_same(&separate, &separate_want);

    // The two modes are different computations: one momentum update over 2B samples against two
    // over B each.
    assert!(
        joint.iter().zip(&separate).any(|((_, a), (_, b))| !a.allclose(b, 1e-4, 1e-5, false)),
        "joint and separate left the same statistics"
    );
}
