//! `mdr_lr_scale`: the mesh depth refinement module trains at its own fraction of the learning
//! rate, the rest of the depth network and the pose network at the full one (issue 17: at the full
//! CPU-scale rate MDR's tanh output saturated).

mod common;

use std::time::Instant;

use structmdc_train::loader::build_batch;
use structmdc_train::Trainer;

/// The trainable variables of the depth network and the pose network, by name.
fn weights(t: &Trainer) -> Vec<(String, Vec<f32>)> {
    let mut v: Vec<(String, Vec<f32>)> = [("model.", &t.model_vs), ("pose_net.", &t.pose_vs)]
        .iter()
        .flat_map(|(prefix, vs)| {
            vs.variables()
                .into_iter()
                .filter(|(_, t)| t.requires_grad())
                .map(move |(n, t)| (format!("{prefix}{n}"), Vec::<f32>::try_from(t.detach().flatten(0, -1)).unwrap()))
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn the_mdr_module_steps_at_its_fraction_of_the_learning_rate() {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 6, 96, 64);
    let step_deltas = |scale: f64| {
        let mut cfg = common::tiny_config(&data, &dir.path().join("run"), 1, [48, 64]);
        cfg.mdr_lr_scale = scale;
        let mut trainer = Trainer::new(&cfg).unwrap();
        let before = weights(&trainer);
        let spec = trainer.loader_spec();
        trainer.train_step(&build_batch(&spec, 0).unwrap(), Instant::now()).unwrap();
        let after = weights(&trainer);
        before
            .into_iter()
            .zip(after)
            .map(|((name, b), (_, a))| (name, a.iter().zip(&b).map(|(x, y)| (x - y) as f64).collect::<Vec<f64>>()))
            .collect::<Vec<_>>()
    };
    let (full, tenth) = (step_deltas(1.0), step_deltas(0.1));
    let mdr_prefix = format!("model.{}.", structmdc_models::MDR_PREFIX);
    let (mut mdr, mut rest) = (0, 0);
    for ((name, a), (_, b)) in full.iter().zip(&tenth) {
        let moved = a.iter().map(|d| d.abs()).fold(0.0, f64::max);
        if moved == 0.0 {
            continue; // not reached by this step's loss
        }
        let expected = if name.starts_with(&mdr_prefix) { 0.1 } else { 1.0 };
        // Adam's first step is lr * g / (|g| + eps): the ratio is the scale, up to the rounding of
        // `p - update` (the weights are ~1e3 times the update).
        let err = a.iter().zip(b).map(|(x, y)| (y - expected * x).abs()).fold(0.0, f64::max);
        assert!(err <= 2e-3 * moved, "{name}: largest step {moved:e}, off the scale {expected} by {err:e}");
        if expected < 1.0 {
            mdr += 1;
        } else {
            rest += 1;
        }
    }
    assert!(mdr >= 11 && rest > 20, "{mdr} MDR tensors and {rest} others moved");
}
