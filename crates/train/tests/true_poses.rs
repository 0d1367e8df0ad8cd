//! `pose_source: ground-truth` (issue 17's diagnostic): the loader delivers each triplet's true
//! relative poses, the same matrices the diagnostics score the pose network against, and a training
//! step with them trains the depth network while the pose network is neither run nor changed.

mod common;

use std::time::Instant;

use structmdc_train::diagnostics::load_triplet;
use structmdc_train::loader::build_batch;
use structmdc_train::{PoseSource, Trainer};
use tch::Device;

#[test]
fn true_poses_reach_the_loss_and_leave_the_pose_network_alone() {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 8, 96, 64);
    let mut cfg = common::tiny_config(&data, &dir.path().join("run"), 2, [48, 64]);
    cfg.pose_source = PoseSource::GroundTruth;
    cfg.batch_size = 1;
    let mut trainer = Trainer::new(&cfg).unwrap();
    let spec = trainer.loader_spec();
    assert!(spec.true_poses, "pose_source ground-truth must ask the loader for the true poses");

    // Batch i holds one triplet; which one is the sampler's business, so find it by its target image.
    let mut seen = 0;
    for index in 0..trainer.data.triplets.len() as u64 {
        let batch = build_batch(&spec, index).unwrap();
        assert_eq!(batch.true_poses.len(), 2 * 16);
        let triplet = trainer
            .data
            .triplets
            .iter()
            .find(|t| {
                let f = load_triplet(&trainer.data, t, Device::Cpu).unwrap();
                let (h, w) = (batch.height as i64, batch.width as i64);
                // The crop is somewhere in the image: the crop's pixels appear in it at some offset.
                let crop = tch::Tensor::from_slice(&batch.image).view([1, 3, h, w]);
                let (ih, iw) = (f.image.size()[2], f.image.size()[3]);
                (0..=ih - h).any(|y| (0..=iw - w).any(|x| f.image.narrow(2, y, h).narrow(3, x, w).allclose(&crop, 0.0, 1e-6, false)))
            })
            .expect("the batch's target is a listed triplet");
        let truth = load_triplet(&trainer.data, triplet, Device::Cpu).unwrap().true_poses;
        for (n, m) in truth.iter().enumerate() {
            let flat: Vec<f64> = m.iter().flatten().copied().collect();
            let got = &batch.true_poses[16 * n..16 * (n + 1)];
            for (a, b) in flat.iter().zip(got) {
                assert!((a - *b as f64).abs() < 1e-6, "neighbour {n}: loader {got:?} vs diagnostics {flat:?}");
            }
            // A real motion, not the identity.
            assert!((flat[3].powi(2) + flat[7].powi(2) + flat[11].powi(2)).sqrt() > 1e-4, "{flat:?}");
        }
        seen += 1;
        if seen == 3 {
            break;
        }
    }

    // A step with the true poses: the depth network changes, the pose network does not.
    let pose_before: Vec<tch::Tensor> = trainer.pose_vs.trainable_variables().iter().map(|t| t.copy()).collect();
    let depth_before: Vec<tch::Tensor> = trainer.model_vs.trainable_variables().iter().map(|t| t.copy()).collect();
    let batch = build_batch(&spec, 0).unwrap();
    let record = trainer.train_step(&batch, Instant::now()).unwrap();
    assert!(record.loss.is_finite() && record.photometric > 0.0, "{record:?}");
    let changed = |before: &[tch::Tensor], vs: &tch::nn::VarStore| before.iter().zip(vs.trainable_variables()).any(|(a, b)| !a.equal(&b));
    assert!(changed(&depth_before, &trainer.model_vs), "the depth network did not learn");
    assert!(!changed(&pose_before, &trainer.pose_vs), "the pose network changed although it was not run");
}
