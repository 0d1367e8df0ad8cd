//! The exponential moving average of the depth network's weights
//! ([`crate::TrainConfig::weight_average_decay`]).
//!
//! Why: at the ablation's batch of 4, Adam keeps moving the weights around a better point; a
//! single checkpoint is one noisy draw (the supervised bound's validation MAE jumped by up to
//! 122 mm between checkpoints, and the mean of three neighbouring checkpoints' weights beat each
//! of them: docs/results/ablation-synth-small.md). The average is what validation scores and what
//! a checkpoint's `model.safetensors` holds; the raw weights the optimiser steps are kept beside
//! it (`model_raw.safetensors`) so that a resume continues the same trajectory.
//!
//! The average covers every variable of the depth network (it has no batch norm, so no running
//! statistics); the pose network is not averaged (it only serves the loss).

use tch::nn::VarStore;
use tch::Tensor;

/// The shadow weights, in the variable store's order of names.
pub struct WeightAverage {
    decay: f64,
    shadow: Vec<(String, Tensor)>,
}

impl WeightAverage {
    /// Starts the average at the store's current weights.
    pub fn new(vs: &VarStore, decay: f64) -> Self {
        let mut names: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        names.sort_by(|a, b| a.0.cmp(&b.0));
        let shadow = tch::no_grad(|| names.into_iter().map(|(n, t)| (n, t.detach().copy())).collect());
        WeightAverage { decay, shadow }
    }

    /// The weight of the old average in the update after optimiser step `step` (1 for the
    /// first): the configured decay `d`, capped early on by `step / (9 + step)` (TensorFlow's
    /// `num_updates` rule), so the average remembers about the last ninth of the steps so far
    /// until `d` takes over (at step 1790 for 0.995). Why not the bias-corrected average: with a
    /// long memory it keeps the first, far-off weights in for hundreds of steps (the supervised
    /// bound's average scored 1499 mm at step 200 against its raw weights' 584).
    pub fn decay_at(&self, step: u64) -> f64 {
        self.decay.min(step as f64 / (9 + step) as f64)
    }

    /// Folds the store's weights after optimiser step `step` (1 for the first) into the average:
    /// `avg <- a avg + (1 - a) w`, `a` = [`Self::decay_at`]`(step)`.
    pub fn update(&mut self, vs: &VarStore, step: u64) {
        let d = self.decay_at(step);
        let vars = vs.variables();
        tch::no_grad(|| {
            for (name, avg) in &mut self.shadow {
                let w = &vars[name.as_str()];
                let _ = avg.lerp_(w, 1.0 - d);
            }
        });
    }

    /// Exchanges the store's weights with the average (twice restores both).
    pub fn swap(&mut self, vs: &VarStore) {
        let vars = vs.variables();
        tch::no_grad(|| {
            for (name, avg) in &mut self.shadow {
                let mut w = vars[name.as_str()].shallow_clone();
                let raw = w.copy();
                w.copy_(avg);
                avg.copy_(&raw);
            }
        });
    }

    /// Runs `f` with the average in the store, then puts the raw weights back.
    pub fn with_average_in<R>(&mut self, vs: &VarStore, f: impl FnOnce() -> R) -> R {
        self.swap(vs);
        let r = f();
        self.swap(vs);
        r
    }

    /// Sets the average to the store's weights (a resume: the checkpoint's `model.safetensors`
    /// loaded into the store holds the average).
    pub fn set_from(&mut self, vs: &VarStore) {
        let vars = vs.variables();
        tch::no_grad(|| {
            for (name, avg) in &mut self.shadow {
                avg.copy_(&vars[name.as_str()]);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{nn, Device, Kind};

    fn store(v: f64) -> VarStore {
        let vs = VarStore::new(Device::Cpu);
        let _ = vs.root().var("w", &[3], nn::Init::Const(v));
        vs
    }

    fn set(vs: &VarStore, v: f64) {
        tch::no_grad(|| {
            let _ = vs.variables()["w"].shallow_clone().fill_(v);
        });
    }

    fn value(vs: &VarStore) -> Vec<f64> {
        Vec::<f64>::try_from(vs.variables()["w"].to_kind(Kind::Double)).unwrap()
    }

    #[test]
    fn the_average_follows_the_recurrence_with_the_early_cap() {
        let vs = store(100.0);
        let mut avg = WeightAverage::new(&vs, 0.5);
        // Steps 1, 2, 3 with weights 4, 8, 2: decays 1/10, 2/11 and 3/12 (the cap, below 0.5).
        for (step, w) in [(1, 4.0), (2, 8.0), (3, 2.0)] {
            set(&vs, w);
            avg.update(&vs, step);
        }
        let a1 = 0.1 * 100.0 + 0.9 * 4.0;
        let a2 = 2.0 / 11.0 * a1 + 9.0 / 11.0 * 8.0;
        let expected = 0.25 * a2 + 0.75 * 2.0;
        avg.with_average_in(&vs, || {
            for v in value(&vs) {
                assert!((v - expected).abs() < 1e-5, "{v} against {expected}");
            }
        });
        // The raw weights are back.
        assert_eq!(value(&vs), vec![2.0; 3]);
        // From step 9 (9 / 18) on the configured 0.5.
        assert_eq!((avg.decay_at(8), avg.decay_at(9), avg.decay_at(100)), (8.0 / 17.0, 0.5, 0.5));
    }

    #[test]
    fn swapping_twice_restores_both_and_set_from_copies() {
        let vs = store(1.0);
        let mut avg = WeightAverage::new(&vs, 0.9);
        set(&vs, 2.0);
        avg.swap(&vs);
        assert_eq!(value(&vs), vec![1.0; 3]);
        avg.swap(&vs);
        assert_eq!(value(&vs), vec![2.0; 3]);
        avg.set_from(&vs);
        set(&vs, 5.0);
        avg.swap(&vs);
        assert_eq!(value(&vs), vec![2.0; 3]);
    }
}
