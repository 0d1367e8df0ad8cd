//! `pose_input: full-frame`: the loader delivers each triplet's whole frames beside the crops, the
//! crops sit at one offset in all three of them, and a training step runs the pose network on them.

mod common;

use std::time::Instant;

use structmdc_train::loader::build_batch;
use structmdc_train::{PoseInput, PoseSource, Supervision, Trainer};
use tch::Tensor;

#[test]
fn the_pose_network_takes_the_whole_frames_around_the_crops() {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (96i64, 64i64);
    let data = common::prepared(dir.path(), 1, 8, w as u32, h as u32);
    let mut cfg = common::tiny_config(&data, &dir.path().join("run"), 2, [48, 64]);
    cfg.batch_size = 2;

    // Only where the pose network runs.
    assert!(!Trainer::new(&cfg).unwrap().loader_spec().pose_full_frames, "the crop is the default");
    cfg.pose_input = PoseInput::FullFrame;
    cfg.pose_source = PoseSource::GroundTruth;
    assert!(!Trainer::new(&cfg).unwrap().loader_spec().pose_full_frames, "the data set's poses run no pose network");
    cfg.supervision = Supervision::PoseOnMesh;
    assert!(Trainer::new(&cfg).unwrap().loader_spec().pose_full_frames, "the warm-up runs the pose network");
    cfg.supervision = Supervision::Unsupervised;
    cfg.pose_source = PoseSource::Network;
    let mut trainer = Trainer::new(&cfg).unwrap();
    let spec = trainer.loader_spec();
    assert!(spec.pose_full_frames);

    let batch = build_batch(&spec, 0).unwrap();
    assert_eq!(batch.pose_frame_size, [h as u32, w as u32]);
    assert_eq!(batch.pose_frames.len() as i64, 2 * 9 * h * w);
    let (ch, cw) = (batch.height as i64, batch.width as i64);
    let frames = Tensor::from_slice(&batch.pose_frames).view([2, 3, 3, h, w]);
    let crops = [&batch.image, &batch.image_prev, &batch.image_next].map(|v| Tensor::from_slice(v).view([2, 3, ch, cw]));
    for b in 0..2 {
        // The target's crop is somewhere in its whole frame; the neighbours' crops at the same place.
        let at = |i: i64, y: i64, x: i64| frames.get(b).get(i).narrow(1, y, ch).narrow(2, x, cw);
        let offset = (0..=h - ch)
            .flat_map(|y| (0..=w - cw).map(move |x| (y, x)))
            .find(|&(y, x)| at(0, y, x).allclose(&crops[0].get(b), 0.0, 1e-6, false))
            .expect("the target crop lies in the target's whole frame");
        for (i, crop) in crops.iter().enumerate().skip(1) {
            assert!(at(i as i64, offset.0, offset.1).allclose(&crop.get(b), 0.0, 1e-6, false), "sample {b}, frame {i}: another offset");
        }
        // Not the same frame three times: the neighbours moved.
        assert!(!frames.get(b).get(0).allclose(&frames.get(b).get(1), 0.0, 1e-6, false));
    }

    // The whole frames, not the crops, reach the pose network: a twin trainer (same seed, same
    // weights) given other whole frames and the same crops gets other poses, so another loss.
    let mut other = batch.clone();
    other.pose_frames.iter_mut().enumerate().for_each(|(i, v)| *v = if i % 3 == 0 { 1.0 - *v } else { *v });
    let twin_loss = Trainer::new(&cfg).unwrap().train_step(&other, Instant::now()).unwrap().loss;

    // A pose network that gives NaN (here from NaN frames) is a refused step, not a crash in the
    // warp's sampling.
    let mut poisoned = batch.clone();
    poisoned.pose_frames.iter_mut().for_each(|v| *v = f32::NAN);
    let refused = Trainer::new(&cfg).unwrap().train_step(&poisoned, Instant::now());
    assert!(matches!(refused, Err(structmdc_train::TrainError::Diverged { .. })), "{refused:?}");

    let pose_before: Vec<Tensor> = trainer.pose_vs.trainable_variables().iter().map(|t| t.copy()).collect();
    let record = trainer.train_step(&batch, Instant::now()).unwrap();
    assert!(record.loss.is_finite() && record.photometric > 0.0, "{record:?}");
    assert_ne!(record.loss, twin_loss, "the pose network did not see the whole frames");
    let same_loss = Trainer::new(&cfg).unwrap().train_step(&batch, Instant::now()).unwrap().loss;
    assert_eq!(record.loss, same_loss, "twin trainers differ on the same batch: the check above proves nothing");
    assert!(
        pose_before.iter().zip(trainer.pose_vs.trainable_variables()).any(|(a, b)| !a.equal(&b)),
        "the pose network did not learn from its whole frames"
    );
}
