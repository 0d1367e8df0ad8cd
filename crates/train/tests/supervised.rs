//! Ground-truth supervision (the supervised upper bound, issue 17 part 3c): the loader delivers the
//! target's cropped ground truth, the loss is L1 to it, the pose network is not run, and a short run
//! halves the validation MAE.

mod common;

use structmdc_train::{read_log, run_training, Supervision, TrainOverrides, TrainRecord, ValRecord};

#[test]
fn ground_truth_supervision_lowers_the_validation_mae() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 2, 8, 96, 64);
    let out = dir.path().join("run");
    let steps = 15;
    let mut cfg = common::tiny_config(&data, &out, steps, [48, 64]);
    cfg.checkpoint_every = 0;
    cfg.val_max_frames = Some(4);
    // The override selects the mode, as `structmdc train --supervision ground-truth` does.
    let o = TrainOverrides { supervision: Some(Supervision::GroundTruth), ..Default::default() };
    let report = run_training(&cfg, &o).expect("training");
    assert_eq!(report.final_step, steps);

    let log: Vec<TrainRecord> = read_log(&out.join("train_log.jsonl"));
    assert_eq!(log.len(), steps as usize);
    for r in &log {
        let l1 = r.ground_truth_l1.expect("the L1 term is logged");
        assert!(l1.is_finite() && l1 > 0.0 && l1 == r.loss, "{r:?}");
        assert!(r.valid_fraction > 0.0, "no ground truth in the batch: {r:?}");
        assert_eq!((r.photometric, r.sparse, r.smoothness), (0.0, 0.0, 0.0));
    }
    let val: Vec<ValRecord> = read_log(&out.join("val_log.jsonl"));
    let (m0, m1) = (val[0].mae_mm().unwrap(), val.last().unwrap().mae_mm().unwrap());
    println!("ground-truth L1 {:.4} -> {:.4} m, val MAE {m0:.1} -> {m1:.1} mm", log[0].loss, log[log.len() - 1].loss);
    assert_eq!((val[0].step, val.last().unwrap().step), (0, steps));
    // Margins a real regression misses (measured on an AMD EPYC: the L1 -74%, the MAE -77%).
    let mean_l1 = |rs: &[TrainRecord]| rs.iter().map(|r| r.loss).sum::<f64>() / rs.len() as f64;
    let (l0, l1) = (mean_l1(&log[..3]), mean_l1(&log[log.len() - 3..]));
    assert!(l1 < 0.5 * l0, "the L1 to ground truth did not halve: {l0} -> {l1}");
    assert!(m1 < 0.5 * m0, "validation MAE did not halve: {m0} -> {m1}");
    // The checkpoint's configuration says how it was trained; the loss curve is drawn.
    let cfg_copy: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("train_config.json")).unwrap()).unwrap();
    assert_eq!(cfg_copy["supervision"], "ground-truth");
    assert!(out.join("loss_curve.png").exists());
}
