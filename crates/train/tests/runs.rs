//! Run folders: `train --init` (fine-tuning starts from imported weights, the authors' Struct-MDC imported
//! from its .pth, or from a training checkpoint with its pose net), refusing a second run over a first, and
//! checkpoints that a killed save half-replaced.

mod common;

use std::path::Path;

use structmdc_models::{import_depth, save_import, AuthorsModel, ImportOptions, IntrinsicsScaling};
use structmdc_train::{run_training, TrainOverrides, Trainer};
use tch::{Device, Tensor};

fn max_diff(a: &tch::nn::VarStore, b: &tch::nn::VarStore) -> f64 {
    let (va, vb) = (a.variables(), b.variables());
    assert_eq!(va.len(), vb.len());
    va.iter().map(|(n, t)| (t - &vb[n]).abs().max().double_value(&[])).fold(0.0, f64::max)
}

#[test]
fn training_starts_from_imported_weights_and_from_a_checkpoints_pose_net() {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 8, 96, 64);
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/official-small/structmdc_depth_model.pth");
    let imported = import_depth(&fixture, AuthorsModel::StructMdc, &ImportOptions::for_dataset("void").unwrap(), Device::Cpu).unwrap();
    let init = dir.path().join("imported");
    save_import(&init, &imported, None).unwrap();

    // The network of the run is the imported one: widths, depth range, the authors' intrinsics scaling.
    let base = common::tiny_config(&data, &dir.path().join("run"), 2, [64, 96]);
    let cfg = base.with_overrides(&TrainOverrides { init: Some(init.clone()), ..Default::default() }).unwrap();
    let model = cfg.model_config();
    assert_eq!(model.encoder_image_filters, vec![8, 8, 16, 16, 16]);
    assert_eq!(model.intrinsics_scaling, IntrinsicsScaling::HalfResolution);
    let tr = Trainer::new(&cfg).unwrap();
    assert_eq!(max_diff(&tr.model_vs, &imported.vs), 0.0);

    // Two steps of fine-tuning move the weights; the checkpoint keeps the imported configuration.
    let report = run_training(&base, &TrainOverrides { init: Some(init.clone()), ..Default::default() }).unwrap();
    let step = report.final_checkpoint.expect("a checkpoint");
    let (vs, cfg2, _) = structmdc_models::load_checkpoint(&step, Device::Cpu).unwrap();
    assert_eq!(cfg2, model);
    assert!(max_diff(&vs, &imported.vs) > 0.0, "training changed nothing");

    // A training checkpoint as --init starts the pose network too.
    let cfg3 = base
        .with_overrides(&TrainOverrides { init: Some(step.clone()), out: Some(dir.path().join("run2")), ..Default::default() })
        .unwrap();
    let tr3 = Trainer::new(&cfg3).unwrap();
    let saved_pose = Tensor::read_safetensors(step.join("pose_net.safetensors")).unwrap();
    for (name, t) in saved_pose {
        let d = (&tr3.pose_vs.variables()[&name] - t).abs().max().double_value(&[]);
        assert_eq!(d, 0.0, "{name}");
    }
    assert_eq!(max_diff(&tr3.model_vs, &vs), 0.0);

    // An --init of another variant than asked for is refused.
    let e = base
        .with_overrides(&TrainOverrides { init: Some(init), variant: Some(structmdc_models::Variant::P), ..Default::default() })
        .unwrap_err();
    assert!(e.to_string().contains("holds a P+L+M+R network"), "{e}");
}

#[test]
fn a_second_run_into_the_same_folder_is_refused_without_resume_or_force() {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 6, 64, 48);
    let out = dir.path().join("run");
    let cfg = common::tiny_config(&data, &out, 1, [48, 64]);
    run_training(&cfg, &TrainOverrides::default()).unwrap();
    let log = std::fs::read_to_string(out.join("train_log.jsonl")).unwrap();
    let e = run_training(&cfg, &TrainOverrides::default()).unwrap_err();
    assert!(e.to_string().contains("already holds a training run"), "{e}");
    assert_eq!(std::fs::read_to_string(out.join("train_log.jsonl")).unwrap(), log, "the first run's log was touched");
    // --force replaces it.
    run_training(&cfg, &TrainOverrides { force: true, ..Default::default() }).unwrap();
    // A crop larger than the images fails before anything is written.
    let out2 = dir.path().join("run-big-crop");
    let big = common::tiny_config(&data, &out2, 1, [96, 64]);
    let e = run_training(&big, &TrainOverrides::default()).unwrap_err();
    assert!(e.to_string().contains("larger than the training images"), "{e}");
    assert!(!out2.exists());
    // The prepared data cannot be the output.
    let inside = common::tiny_config(&data, &data.join("runs"), 1, [48, 64]);
    let e = run_training(&inside, &TrainOverrides::default()).unwrap_err();
    assert!(e.to_string().contains("inside"), "{e}");
}

#[test]
fn a_half_replaced_checkpoint_is_put_back_and_foreign_folders_are_left_alone() {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 6, 64, 48);
    let out = dir.path().join("run");
    let cfg = common::tiny_config(&data, &out, 1, [48, 64]);
    let step = run_training(&cfg, &TrainOverrides::default()).unwrap().final_checkpoint.unwrap();
    let root = out.join("checkpoints");
    // A save killed between its two renames: the old step-1 moved aside, the new one never arrived.
    let aside = root.join(".step-1.partial-old-4000000");
    std::fs::rename(&step, &aside).unwrap();
    let unfinished = root.join(".step-2.partial-4000001");
    std::fs::create_dir_all(&unfinished).unwrap();
    let foreign = root.join(".my-notes.partial-backup");
    std::fs::create_dir_all(&foreign).unwrap();
    let latest = structmdc_train::latest_checkpoint(&out).unwrap().unwrap();
    assert_eq!(latest, step);
    assert!(step.is_dir() && !aside.exists(), "step-1 was not put back");
    structmdc_train::verify_checkpoint(&step).unwrap();
    assert!(!unfinished.exists(), "a dead save's partial folder stays");
    assert!(foreign.exists(), "a folder that is not ours was removed");
}

/// `best_validation_checkpoint` picks the checkpoint of the lowest validation MAE among the steps a
/// run saved; a step validated again after a resume counts with its newer record, and a validated
/// step without a checkpoint (the untrained step 0, a kill before the save) is passed over.
#[test]
fn the_best_validation_checkpoint_is_the_saved_step_with_the_lowest_mae() {
    use structmdc_train::{best_validation_checkpoint, read_log, ValRecord, VAL_LOG};
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 8, 96, 64);
    let out = dir.path().join("run");
    let mut cfg = common::tiny_config(&data, &out, 6, [64, 96]);
    (cfg.checkpoint_every, cfg.validate_every, cfg.validate_at_start) = (2, 2, true);
    // No periodic validation before step 3 (step 2's checkpoint is still saved).
    cfg.validation_start_step = 3;
    assert_eq!(best_validation_checkpoint(&out).unwrap(), None, "no run yet");
    run_training(&cfg, &TrainOverrides::default()).unwrap();
    let logged: Vec<ValRecord> = read_log(&out.join(VAL_LOG));
    assert_eq!(logged.iter().map(|r| r.step).collect::<Vec<_>>(), vec![0, 4, 6]);
    let (dir_of, record) = best_validation_checkpoint(&out).unwrap().expect("a validated checkpoint");
    let lowest = logged[1..].iter().min_by(|a, b| a.mae_mm().unwrap().total_cmp(&b.mae_mm().unwrap())).unwrap();
    assert_eq!((dir_of.clone(), &record), (out.join("checkpoints").join(format!("step-{}", lowest.step)), lowest));

    // Planted MAEs: step 0 (no checkpoint) and step 8 (never saved) are lowest but not eligible;
    // step 2's first record is overruled by its second; 4 and 6 tie, the earlier wins.
    let plant = |planted: &[(u64, f64, f64)]| {
        let lines: Vec<String> = planted
            .iter()
            .map(|&(step, mae, rmse)| {
                let mut r = logged[0].clone();
                r.step = step;
                let m = r.metrics.as_mut().unwrap();
                (m.mae_mm, m.rmse_mm) = (mae, rmse);
                serde_json::to_string(&r).unwrap()
            })
            .collect();
        std::fs::write(out.join(VAL_LOG), lines.join("\n") + "\n").unwrap();
    };
    plant(&[(0, 1.0, 1.0), (2, 100.0, 1.0), (4, 300.0, 1.0), (6, 300.0, 1.0), (8, 5.0, 1.0), (2, 400.0, 1.0)]);
    let (dir_of, record) = best_validation_checkpoint(&out).unwrap().unwrap();
    assert_eq!((dir_of, record.step, record.mae_mm()), (out.join("checkpoints").join("step-4"), 4, Some(300.0)));

    // `best-mae-rmse` from the run's validation_start_step (3): step 2 is best on both but before
    // it; 4 and 6 are equal at 3 decimals, the later is kept; step 8 has no checkpoint.
    use structmdc_train::best_mae_rmse_checkpoint;
    plant(&[(2, 1.0, 1.0), (4, 300.0004, 500.0), (6, 299.9996, 500.0), (8, 5.0, 5.0)]);
    let (dir_of, record) = best_mae_rmse_checkpoint(&out).unwrap().unwrap();
    assert_eq!((dir_of, record.step), (out.join("checkpoints").join("step-6"), 6));
    // Step 6's better MAE with a worse RMSE is not taken: step 4 stays.
    plant(&[(4, 300.0, 500.0), (6, 200.0, 500.002)]);
    assert_eq!(best_mae_rmse_checkpoint(&out).unwrap().unwrap().1.step, 4);
}
