//! A short unsupervised run on synthetic data learns something: the photometric loss falls and
//! the validation MAE against ground truth falls by more than 40% from its step-0 value.

mod common;

use structmdc_train::{read_log, run_training, verify_checkpoint, TrainOverrides, TrainRecord, ValRecord};

#[test]
fn short_run_on_synthetic_data_learns() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 2, 12, 104, 80);
    let out = dir.path().join("run");
    let steps = 40;
    let cfg = common::tiny_config(&data, &out, steps, [64, 96]);
    let report = run_training(&cfg, &TrainOverrides::default()).expect("training");
    assert_eq!(report.start_step, 0);
    assert_eq!(report.final_step, steps);

    let log: Vec<TrainRecord> = read_log(&out.join("train_log.jsonl"));
    assert_eq!(log.len(), steps as usize);
    assert!(log.iter().enumerate().all(|(i, r)| r.step == i as u64 + 1));
    let mean = |rs: &[TrainRecord], f: fn(&TrainRecord) -> f64| rs.iter().map(f).sum::<f64>() / rs.len() as f64;
    let (head, tail) = (&log[..8], &log[log.len() - 8..]);
    let (p0, p1) = (mean(head, |r| r.photometric), mean(tail, |r| r.photometric));
    let (s0, s1) = (mean(head, |r| r.sparse), mean(tail, |r| r.sparse));
    let val: Vec<ValRecord> = read_log(&out.join("val_log.jsonl"));
    assert_eq!(val.first().map(|v| v.step), Some(0));
    assert_eq!(val.last().map(|v| v.step), Some(steps));
    let (m0, m1) = (val[0].mae_mm().unwrap(), val.last().unwrap().mae_mm().unwrap());
    println!(
        "photometric {p0:.4} -> {p1:.4}, sparse {s0:.4} -> {s1:.4}, val MAE {m0:.1} -> {m1:.1} mm, \
         {:.2} steps/s (loading {:.3} s, forward {:.3} s, backward {:.3} s a step)",
        report.steps_per_second, report.mean_times.loading_s, report.mean_times.forward_s, report.mean_times.backward_s
    );
    // Margins a real regression misses (a term that stops reaching the weights, a wrong rate or
    // sign leaves a loss flat to within a few per cent) and rounding on another CPU does not.
    // Measured on an AMD EPYC: photometric -28 to -31%, sparse -79%, validation MAE -65 to -73%
    // (the spread is rounding alone: libtorch's kernels under two ATEN_CPU_CAPABILITY settings, and
    // the closed-form K^-1 against the LU inverse).
    assert!(p1 < 0.9 * p0, "photometric loss did not fall by 10%: {p0} -> {p1}");
    assert!(s1 < 0.5 * s0, "sparse loss did not halve: {s0} -> {s1}");
    assert!(m1 < 0.6 * m0, "validation MAE did not fall by 40%: {m0} -> {m1}");
    // Every term is logged and finite; the schedule's lr is what was used.
    assert!(log.iter().all(|r| r.loss.is_finite() && r.smoothness.is_finite() && r.lr == 2e-3));
    // Checkpoints at 10, 20, 30, 40; latest names the last; all load.
    let cps = structmdc_train::list_checkpoints(&out).unwrap();
    assert_eq!(cps.iter().map(|c| c.0).collect::<Vec<_>>(), vec![10, 20, 30, 40]);
    assert_eq!(structmdc_train::latest_checkpoint(&out).unwrap().unwrap(), cps[3].1);
    for (step, path) in &cps {
        assert_eq!(verify_checkpoint(path).unwrap().step, *step);
    }
    // The depth network alone loads with the models crate (as evaluation will).
    let (_, mc, _) = structmdc_models::load_checkpoint(&cps[3].1, tch::Device::Cpu).unwrap();
    assert_eq!(mc.variant, structmdc_models::Variant::PLMR);
    let png = image::open(out.join("loss_curve.png")).unwrap();
    assert_eq!((png.width(), png.height()), (900, 600));
}
