//! `weight_average_decay`: validation and `model.safetensors` hold the exponential moving average
//! of the depth network's weights, the raw weights stay the optimiser's (saved beside for
//! resumes), and a resumed run averages as an uninterrupted one.

mod common;

use std::path::Path;

use structmdc_train::{check_resume, latest_checkpoint, read_log, run_training, TrainOverrides, ValRecord};
use tch::Tensor;

fn values(path: &Path) -> Vec<(String, Vec<u32>)> {
    let mut t = Tensor::read_safetensors(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    t.sort_by(|a, b| a.0.cmp(&b.0));
    t.into_iter().map(|(n, x)| (n, Vec::<f32>::try_from(x.flatten(0, -1)).unwrap().iter().map(|v| v.to_bits()).collect())).collect()
}

#[test]
fn the_average_is_validated_and_saved_the_raw_weights_train_on_and_a_resume_averages_alike() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 2, 8, 96, 64);
    let steps = 4;
    let mut plain = common::tiny_config(&data, &dir.path().join("plain"), steps, [48, 64]);
    plain.checkpoint_every = 2;
    plain.validate_every = 2;
    plain.val_max_frames = Some(2);
    run_training(&plain, &TrainOverrides::default()).expect("run without the average");
    let averaged = structmdc_train::TrainConfig { out: dir.path().join("averaged"), weight_average_decay: Some(0.8), ..plain.clone() };
    run_training(&averaged, &TrainOverrides::default()).expect("run with the average");

    let (p, a) = (latest_checkpoint(&plain.out).unwrap().unwrap(), latest_checkpoint(&averaged.out).unwrap().unwrap());
    // The optimiser's weights are those of the run without the average, bit for bit.
    assert_eq!(values(&a.join("model_raw.safetensors")), values(&p.join("model.safetensors")));
    assert_eq!(values(&a.join("pose_net.safetensors")), values(&p.join("pose_net.safetensors")));
    assert!(!p.join("model_raw.safetensors").exists());
    // What the checkpoint holds for eval is another set of weights.
    let (avg, raw) = (values(&a.join("model.safetensors")), values(&a.join("model_raw.safetensors")));
    assert_eq!(avg.iter().map(|t| &t.0).collect::<Vec<_>>(), raw.iter().map(|t| &t.0).collect::<Vec<_>>());
    assert_ne!(avg, raw, "the average equals the raw weights");

    // Validation scored both: the raw weights' record is the plain run's, the average's differs.
    let (vp, va): (Vec<ValRecord>, Vec<ValRecord>) =
        (read_log(&plain.out.join("val_log.jsonl")), read_log(&averaged.out.join("val_log.jsonl")));
    assert_eq!(vp.len(), va.len());
    assert!(vp.len() >= 3, "{} validations", vp.len());
    for (p, a) in vp.iter().zip(&va) {
        assert_eq!(p.step, a.step);
        assert_eq!(a.raw_metrics, p.metrics, "step {}", a.step);
        assert!(p.raw_metrics.is_none());
    }
    // best-validation chooses among both kinds of weights of the saved steps.
    let (path, record) = structmdc_train::best_validation_checkpoint(&averaged.out).unwrap().expect("a best checkpoint");
    let lowest =
        va.iter().filter(|r| r.step > 0).flat_map(|r| [r.metrics, r.raw_metrics]).flatten().map(|m| m.mae_mm).fold(f64::INFINITY, f64::min);
    assert_eq!(record.mae_mm(), Some(lowest));
    let is_raw = path.file_name().is_some_and(|f| f == "model_raw.safetensors");
    let scored = va.iter().find(|r| r.step == record.step).unwrap();
    assert_eq!(if is_raw { scored.raw_metrics } else { scored.metrics }.map(|m| m.mae_mm), Some(lowest), "{path:?}");
    // At step 0 nothing has been averaged yet.
    assert_eq!(va[0].metrics, va[0].raw_metrics);
    assert_ne!(va.last().unwrap().metrics, va.last().unwrap().raw_metrics);

    // Half the run, then a resume: the same average and raw weights as the run done at once.
    let halves = structmdc_train::TrainConfig { out: dir.path().join("halves"), ..averaged.clone() };
    run_training(&halves, &TrainOverrides { steps: Some(steps / 2), ..Default::default() }).expect("first half");
    run_training(&halves, &TrainOverrides { resume: true, ..Default::default() }).expect("resumed half");
    let h = latest_checkpoint(&halves.out).unwrap().unwrap();
    assert!(h.ends_with(format!("step-{steps}")), "{h:?}");
    for f in ["model.safetensors", "model_raw.safetensors", "pose_net.safetensors"] {
        assert_eq!(values(&h.join(f)), values(&a.join(f)), "{f} after the resume");
    }
    structmdc_train::verify_checkpoint(&h).expect("the averaged checkpoint verifies");

    // The decay shapes what a checkpoint holds: a resume that changes it is refused.
    let changed = structmdc_train::TrainConfig { weight_average_decay: Some(0.9), ..averaged.clone() };
    let check = check_resume(&averaged, &changed, 2, 10);
    assert!(check.refused.iter().any(|c| c.field == "weight_average_decay"), "{check:?}");
    let off = structmdc_train::TrainConfig { weight_average_decay: None, ..averaged.clone() };
    assert!(check_resume(&averaged, &off, 2, 10).refused.iter().any(|c| c.field == "weight_average_decay"));
}
