//! Adam written by hand over named trainable tensors, so that its state can be checkpointed.
//!
//! tch's `nn::Optimizer` keeps Adam's moment estimates inside libtorch's C++ optimiser object and
//! exposes no way to read or write them, so a run resumed with it would restart the moments at
//! zero (a different trajectory: the first steps after a resume take bias-corrected steps of size
//! ~lr in every coordinate). Here the first and second moments `m`, `v` are ordinary tensors
//! keyed by variable name and saved next to the weights; the step count drives bias correction.
//! The update is PyTorch's `torch.optim.Adam` without weight decay or amsgrad:
//!
//! ```text
//! m = b1 m + (1 - b1) g;  v = b2 v + (1 - b2) g^2
//! p = p - lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use tch::{nn::VarStore, Kind, Tensor};

use crate::config::AdamConfig;
use crate::error::{Result, TrainError};

/// One trainable tensor with its moment estimates.
#[derive(Debug)]
struct Slot {
    name: String,
    param: Tensor,
    m: Tensor,
    v: Tensor,
    /// This variable's learning rate is `lr * lr_scale` ([`Adam::scale_lr`]).
    lr_scale: f64,
}

/// Adam over the trainable variables of one or more var stores (each given a name prefix).
#[derive(Debug)]
pub struct Adam {
    cfg: AdamConfig,
    slots: Vec<Slot>,
    step: u64,
}

impl Adam {
    /// Collects every variable that requires grad (batch-norm running statistics do not) of each
    /// `(prefix, store)`, in name order, with zero moments.
    pub fn new(stores: &[(&str, &VarStore)], cfg: AdamConfig) -> Self {
        let mut slots = Vec::new();
        for (prefix, vs) in stores {
            let vars: BTreeMap<String, Tensor> = vs.variables().into_iter().collect();
            for (name, param) in vars {
                if !param.requires_grad() {
                    continue;
                }
                let m = tch::no_grad(|| param.zeros_like());
                let v = tch::no_grad(|| param.zeros_like());
                slots.push(Slot { name: format!("{prefix}{name}"), param, m, v, lr_scale: 1.0 });
            }
        }
        Adam { cfg, slots, step: 0 }
    }

    /// Scales the learning rate of the variables whose name starts with `prefix` (e.g. the pose
    /// network's, whose outputs are scaled by 0.01 and learn slowly at the depth network's rate).
    pub fn scale_lr(&mut self, prefix: &str, scale: f64) {
        for s in self.slots.iter_mut().filter(|s| s.name.starts_with(prefix)) {
            s.lr_scale = scale;
        }
    }

    /// Optimiser steps taken so far (the `t` of bias correction).
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Number of trainable tensors and of scalar parameters.
    pub fn sizes(&self) -> (usize, i64) {
        (self.slots.len(), self.slots.iter().map(|s| s.param.numel() as i64).sum())
    }

    /// Zeroes every gradient (call before `backward`).
    pub fn zero_grad(&mut self) {
        for s in &mut self.slots {
            s.param.zero_grad();
        }
    }

    /// One update with learning rate `lr`. Parameters without a gradient (not reached by the
    /// loss) keep their value and moments, as in PyTorch.
    pub fn step(&mut self, lr: f64) {
        self.step += 1;
        let AdamConfig { beta1, beta2, eps } = self.cfg;
        let t = self.step as i32;
        let bias1 = 1.0 - beta1.powi(t);
        let bias2 = 1.0 - beta2.powi(t);
        tch::no_grad(|| {
            for s in &mut self.slots {
                let g = s.param.grad();
                if !g.defined() {
                    continue;
                }
                let _ = s.m.g_mul_scalar_(beta1).g_add_(&(&g * (1.0 - beta1)));
                let _ = s.v.g_mul_scalar_(beta2).g_add_(&(&g * &g * (1.0 - beta2)));
                let denom = (&s.v / bias2).sqrt() + eps;
                let update = (&s.m / &denom) * (lr * s.lr_scale / bias1);
                let _ = s.param.g_sub_(&update);
            }
        });
    }

    /// Writes the moments (`m.<name>`, `v.<name>`) and the step count (a 0-d int64 `step`) to a
    /// safetensors file. Not atomic by itself: the checkpoint folder is.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut named: Vec<(String, Tensor)> = Vec::with_capacity(2 * self.slots.len() + 1);
        for s in &self.slots {
            named.push((format!("m.{}", s.name), s.m.to_device(tch::Device::Cpu)));
            named.push((format!("v.{}", s.name), s.v.to_device(tch::Device::Cpu)));
        }
        named.push(("step".into(), Tensor::from(self.step as i64)));
        Tensor::write_safetensors(&named, path).map_err(|e| TrainError::checkpoint(path, e))
    }

    /// Restores moments and step count saved by [`Adam::save`]; every trainable tensor must be
    /// present with its shape, and nothing else may be (else the error names what differs, and
    /// nothing is changed).
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let file: BTreeMap<String, Tensor> =
            Tensor::read_safetensors(path).map_err(|e| TrainError::checkpoint(path, e))?.into_iter().collect();
        let step = file.get("step").ok_or_else(|| TrainError::checkpoint(path, "no `step` entry"))?;
        if step.numel() != 1 {
            return Err(TrainError::checkpoint(path, "`step` must hold one number"));
        }
        if !matches!(step.kind(), Kind::Int64 | Kind::Int | Kind::Int16 | Kind::Int8 | Kind::Uint8) {
            return Err(TrainError::checkpoint(path, format!("`step` is {:?}, expected an integer", step.kind())));
        }
        // 0-d (what `save` writes) or a one-element vector (older checkpoints).
        let step = step.reshape([1]).to_kind(Kind::Int64).int64_value(&[0]);
        if step < 0 {
            return Err(TrainError::checkpoint(path, format!("negative step {step}")));
        }
        if file.len() != 2 * self.slots.len() + 1 {
            return Err(TrainError::checkpoint(
                path,
                format!("{} optimiser entries, expected {} (2 per trainable tensor + step)", file.len(), 2 * self.slots.len() + 1),
            ));
        }
        for s in &self.slots {
            for key in [format!("m.{}", s.name), format!("v.{}", s.name)] {
                match file.get(&key) {
                    None => return Err(TrainError::checkpoint(path, format!("missing {key}"))),
                    Some(t) if t.size() != s.param.size() => {
                        return Err(TrainError::checkpoint(path, format!("{key} has shape {:?}, expected {:?}", t.size(), s.param.size())))
                    }
                    Some(_) => {}
                }
            }
        }
        tch::no_grad(|| {
            for s in &mut self.slots {
                let dev = s.param.device();
                s.m.copy_(&file[&format!("m.{}", s.name)].to_kind(s.m.kind()).to_device(dev));
                s.v.copy_(&file[&format!("v.{}", s.name)].to_kind(s.v.kind()).to_device(dev));
            }
        });
        self.step = step as u64;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::{self, Module, OptimizerConfig};
    use tch::Device;

    fn problem(seed: i64) -> (VarStore, nn::Linear, Tensor, Tensor) {
        let _seeded = structmdc_models::seed_generator(seed);
        let vs = VarStore::new(Device::Cpu);
        let lin = nn::linear(vs.root() / "lin", 5, 3, Default::default());
        let x = Tensor::randn([16, 5], (Kind::Float, Device::Cpu));
        let y = Tensor::randn([16, 3], (Kind::Float, Device::Cpu));
        (vs, lin, x, y)
    }

    fn loss(lin: &nn::Linear, x: &Tensor, y: &Tensor) -> Tensor {
        let residual = lin.forward(x) - y;
        residual.pow_tensor_scalar(2).mean(residual.kind())
    }

    /// Same trajectory as libtorch's own Adam (torch.optim.Adam semantics) on a small regression.
    ///
    /// In float64: the two implementations order the same arithmetic differently, and in float32
    /// each of the 25 steps may leave the weights (up to 0.8) an ulp (6e-8) apart, which the
    /// gradients feed back into later steps; libtorch's element-wise kernels (FMA, vector width) vary
    /// by CPU. In float32, 3e-8 was measured against a bound of 1e-6 that 25 such ulps (1.5e-6) can
    /// pass; in float64 the same rounding is ~1e-16 a step (1e-15 measured after 25), and 1e-12
    /// still fails a real difference of formula (a bias correction dropped moves the first step,
    /// and the weights, by ~1e-2).
    #[test]
    fn matches_libtorch_adam() {
        let (mut vs_a, lin_a, x, y) = problem(3);
        // Same starting weights by copy (the global seed is shared with tests running in parallel).
        let (mut vs_b, lin_b, _, _) = problem(4);
        vs_a.double();
        vs_b.double();
        let (x, y) = (x.to_kind(Kind::Double), y.to_kind(Kind::Double));
        vs_b.copy(&vs_a).unwrap();
        let before = tch::no_grad(|| loss(&lin_a, &x, &y).double_value(&[]));
        let mut ours = Adam::new(&[("", &vs_a)], AdamConfig::default());
        let mut theirs = nn::Adam { beta1: 0.9, beta2: 0.999, wd: 0.0, eps: 1e-8, amsgrad: false }.build(&vs_b, 1e-2).unwrap();
        for _ in 0..25 {
            ours.zero_grad();
            loss(&lin_a, &x, &y).backward();
            ours.step(1e-2);
            theirs.backward_step(&loss(&lin_b, &x, &y));
        }
        for (name, a) in vs_a.variables() {
            let b = &vs_b.variables()[&name];
            assert_eq!(a.kind(), Kind::Double, "{name}");
            let diff = (&a - b).abs().max().double_value(&[]);
            eprintln!("{name}: ours vs libtorch's Adam {diff:.2e} (float64)");
            assert!(diff < 1e-12, "{name}: max difference {diff}");
        }
        // And it actually optimised.
        assert!(loss(&lin_a, &x, &y).double_value(&[]) < 0.8 * before);
    }

    /// A scaled group moves exactly `scale` times as far per step as with the plain rate (Adam's
    /// update is linear in the rate), the others exactly as before.
    #[test]
    fn scaled_learning_rate_applies_to_its_prefix_only() {
        let (vs_a, lin_a, x, y) = problem(5);
        let (mut vs_b, lin_b, _, _) = problem(6);
        vs_b.copy(&vs_a).unwrap();
        let start: Vec<(String, Tensor)> = vs_a.variables().into_iter().map(|(n, t)| (n, t.detach().copy())).collect();
        let mut plain = Adam::new(&[("a.", &vs_a)], AdamConfig::default());
        let mut scaled = Adam::new(&[("b.", &vs_b)], AdamConfig::default());
        scaled.scale_lr("b.", 3.0);
        scaled.scale_lr("nothing.", 100.0);
        for (opt, lin) in [(&mut plain, &lin_a), (&mut scaled, &lin_b)] {
            opt.zero_grad();
            loss(lin, &x, &y).backward();
            opt.step(1e-3);
        }
        for (name, t0) in &start {
            let da = &vs_a.variables()[name] - t0;
            let db = &vs_b.variables()[name] - t0;
            let diff = (&db - &da * 3.0).abs().max().double_value(&[]);
            assert!(diff < 1e-6, "{name}: {diff}"); // f32 rounding of steps of ~1e-3
            assert!(da.abs().max().double_value(&[]) > 1e-4, "{name} moved");
        }
    }

    /// Saving after k steps and loading into a fresh optimiser continues the same trajectory.
    #[test]
    fn save_load_continues_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("adam.safetensors");
        let (vs_a, lin_a, x, y) = problem(5);
        let mut a = Adam::new(&[("model.", &vs_a)], AdamConfig::default());
        for _ in 0..4 {
            a.zero_grad();
            loss(&lin_a, &x, &y).backward();
            a.step(1e-2);
        }
        a.save(&path).unwrap();
        // A second model with the same weights and the loaded moments.
        let (mut vs_b, lin_b, _, _) = problem(99);
        vs_b.copy(&vs_a).unwrap();
        let mut b = Adam::new(&[("model.", &vs_b)], AdamConfig::default());
        b.load(&path).unwrap();
        assert_eq!(b.step_count(), 4);
        // A third copy of the weights with a fresh optimiser (zero moments) goes elsewhere.
        let (mut vs_c, lin_c, _, _) = problem(7);
        vs_c.copy(&vs_a).unwrap();
        let mut c = Adam::new(&[("model.", &vs_c)], AdamConfig::default());
        for opt in [(&mut a, &lin_a), (&mut b, &lin_b), (&mut c, &lin_c)] {
            opt.0.zero_grad();
            loss(opt.1, &x, &y).backward();
            opt.0.step(1e-2);
        }
        for (name, t) in vs_a.variables() {
            let d = (&t - &vs_b.variables()[&name]).abs().max().double_value(&[]);
            assert_eq!(d, 0.0, "{name}");
        }
        let w = "lin.weight";
        assert!((&vs_c.variables()[w] - &vs_b.variables()[w]).abs().max().double_value(&[]) > 1e-4);
    }

    /// The step count is a 0-d int64 tensor, as documented; one-element vectors (older files) load
    /// too, a float step does not.
    #[test]
    fn step_is_a_0d_integer_tensor() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("adam.safetensors");
        let (vs, _, _, _) = problem(2);
        let mut a = Adam::new(&[("model.", &vs)], AdamConfig::default());
        a.step = 7;
        a.save(&path).unwrap();
        let file: BTreeMap<String, Tensor> = Tensor::read_safetensors(&path).unwrap().into_iter().collect();
        assert_eq!(file["step"].size(), Vec::<i64>::new());
        assert_eq!(file["step"].kind(), Kind::Int64);
        let with_step = |step: Tensor| {
            let mut named: Vec<(String, Tensor)> =
                file.iter().filter(|(k, _)| *k != "step").map(|(k, v)| (k.clone(), v.shallow_clone())).collect();
            named.push(("step".into(), step));
            Tensor::write_safetensors(&named, &path).unwrap();
            let mut b = Adam::new(&[("model.", &vs)], AdamConfig::default());
            b.load(&path).map(|_| b.step_count()).map_err(|e| e.to_string())
        };
        assert_eq!(with_step(Tensor::from(9i64)), Ok(9));
        assert_eq!(with_step(Tensor::from_slice(&[11i64])), Ok(11));
        let e = with_step(Tensor::from(3.0f32)).unwrap_err();
        assert!(e.contains("expected an integer"), "{e}");
    }

    #[test]
    fn load_rejects_mismatch() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("adam.safetensors");
        let (vs, _, _, _) = problem(1);
        Adam::new(&[("a.", &vs)], AdamConfig::default()).save(&path).unwrap();
        let mut other = Adam::new(&[("b.", &vs)], AdamConfig::default());
        let err = other.load(&path).unwrap_err().to_string();
        assert!(err.contains("missing m.b.lin"), "{err}");
        std::fs::write(&path, b"not a safetensors file").unwrap();
        assert!(other.load(&path).is_err());
    }
}
