//! Resuming a run under a configuration: which fields of [`TrainConfig`] shape the weights.
//!
//! `train --resume` continues from `OUT/checkpoints/latest`, whose `state.json` holds the
//! configuration the weights were trained with. [`check_resume`] compares it with the resuming
//! run's configuration field by field:
//!
//! - a field that shapes the trajectory (what is trained, on which data, with which losses,
//!   rates, augmentation and seed) must be unchanged, or the resume is refused
//!   ([`crate::TrainError::ResumeConfigChanged`]) before anything in the run folder is touched;
//! - a field that does not (the run's length, as long as it is not below the checkpoint's step; a
//!   learning-rate schedule that differs only after the checkpoint's step; validation, checkpoint
//!   and logging cadence; threads; the device; `deterministic`; the run folder's name) may change:
//!   the resume goes on, records the change in `OUT/resumes.jsonl` ([`ResumeRecord`]) and rewrites
//!   `train_config.json`, so that file always describes the weights.
//!
//! Threads, the device and `deterministic` (which cuDNN algorithms run) change floating-point
//! rounding, not what is computed: a resumed run then agrees with an uninterrupted one to
//! rounding, not bit for bit (`tests/kill_resume.rs` keeps both).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::config::TrainConfig;

/// The run folder's record of every resume: one [`ResumeRecord`] a line.
pub const RESUME_LOG: &str = "resumes.jsonl";

/// One field whose value differs between a checkpoint's configuration and the resuming one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConfigChange {
    /// The field's dotted path in the configuration's JSON (`loss.weights.w_s`).
    pub field: String,
    /// The checkpoint's value (`null`: absent).
    pub old: Value,
    /// The resuming run's value.
    pub new: Value,
    /// Why the change is refused, where the values alone do not say.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl std::fmt::Display for ConfigChange {
    /// `loss.weights.w_s 0.6 -> 2.0`, with the note in parentheses.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {} -> {}", self.field, show(&self.old), show(&self.new))?;
        if let Some(n) = &self.note {
            write!(f, " ({n})")?;
        }
        Ok(())
    }
}

/// A value as a person reads it: strings unquoted, `none` for null, JSON otherwise.
fn show(v: &Value) -> String {
    match v {
        Value::Null => "none".into(),
        Value::String(s) if !s.is_empty() => s.clone(),
        other => other.to_string(),
    }
}

/// `a -> b, c -> d`: the changes of an error message.
pub fn describe(changes: &[ConfigChange]) -> String {
    changes.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ")
}

/// One line of [`RESUME_LOG`]: a resume from `step`, with the fields it changed (empty: none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResumeRecord {
    /// The checkpoint's step, where the resumed run goes on.
    pub step: u64,
    /// The checkpoint folder resumed from, relative to the run folder (`checkpoints/step-300`).
    pub checkpoint: PathBuf,
    /// Fields that differ from the checkpoint's configuration (none of them shapes the weights).
    pub changes: Vec<ConfigChange>,
}

/// The outcome of [`check_resume`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ResumeCheck {
    /// Changes that shape the trajectory: the resume is refused when there is any.
    pub refused: Vec<ConfigChange>,
    /// Changes that do not: accepted and recorded.
    pub accepted: Vec<ConfigChange>,
}

/// Collects changes into the refused or the accepted list.
struct Classifier<'a> {
    check: &'a mut ResumeCheck,
}

impl Classifier<'_> {
    /// `field` shapes the weights: refused when it differs.
    fn shapes<T: Serialize>(&mut self, field: &str, old: &T, new: &T) {
        diff(field, &to_value(old), &to_value(new), None, &mut self.check.refused);
    }

    /// `field` does not shape the weights: accepted (and recorded) when it differs.
    fn free<T: Serialize>(&mut self, field: &str, old: &T, new: &T) {
        diff(field, &to_value(old), &to_value(new), None, &mut self.check.accepted);
    }

    /// A folder that shapes the weights (the data, an `init` checkpoint): another spelling of the
    /// same folder (relative against absolute, a link) is the same folder.
    fn shapes_path(&mut self, field: &str, old: Option<&Path>, new: Option<&Path>) {
        let same = match (old, new) {
            (Some(a), Some(b)) => a == b || structmdc_features::same_file(a, b),
            (a, b) => a == b,
        };
        if !same {
            self.shapes(field, &old, &new);
        }
    }
}

fn to_value<T: Serialize>(v: &T) -> Value {
    // TrainConfig's parts are plain data; serialising them cannot fail.
    serde_json::to_value(v).unwrap_or(Value::Null)
}

/// The leaves of `old` and `new` that differ, as changes under `field` (objects by key, anything
/// else as a whole).
fn diff(field: &str, old: &Value, new: &Value, note: Option<&str>, out: &mut Vec<ConfigChange>) {
    match (old, new) {
        (Value::Object(a), Value::Object(b)) => {
            let mut keys: Vec<&String> = a.keys().chain(b.keys().filter(|k| !a.contains_key(*k))).collect();
            keys.sort();
            for k in keys {
                let (x, y) = (a.get(k).unwrap_or(&Value::Null), b.get(k).unwrap_or(&Value::Null));
                diff(&format!("{field}.{k}"), x, y, note, out);
            }
        }
        _ if old == new => {}
        _ => out.push(ConfigChange { field: field.into(), old: old.clone(), new: new.clone(), note: note.map(String::from) }),
    }
}

/// Compares the configuration a checkpoint at `step` was trained with (`checkpoint`, from its
/// `state.json`) with the one a run resumes it under (`new`); `triplets` is the training set's
/// size (to count a run's length in epochs and an epoch schedule in steps).
pub fn check_resume(checkpoint: &TrainConfig, new: &TrainConfig, step: u64, triplets: usize) -> ResumeCheck {
    let old = checkpoint;
    let mut check = ResumeCheck::default();
    let mut c = Classifier { check: &mut check };
    // Every field by name, without `..`: a field added to TrainConfig does not compile here until
    // it is classified.
    let TrainConfig {
        comment,
        data,
        out,
        variant,
        model_size: _,
        model: _,
        pose_net: _,
        steps: _,
        epochs: _,
        batch_size,
        crop,
        lr_schedule: _,
        schedule_unit: _,
        adam,
        loss,
        supervision,
        augment,
        budget,
        pose_source,
        pose_pairs,
        pose_input,
        pose_lr_scale,
        mdr_lr_scale,
        weight_average_decay,
        validation_sequences,
        mesh,
        fill_mode,
        metrics,
        checkpoint_every,
        validate_every,
        val_max_frames,
        validate_at_start,
        validation_start_step,
        val_crop_margin,
        seed,
        threads,
        loader_threads,
        prefetch_batches,
        device,
        deterministic,
        progress,
        init,
        pose_init,
        authors_training_k_offset,
        precision,
    } = new;

    // What is trained: the ablation variant and the networks' widths. `model_size`, `model` and
    // `pose_net` are compared through the networks they give (a `model` spelling out the tiny
    // widths is the tiny network); the variant is named once, not again inside the model.
    c.shapes("variant", &old.variant, variant);
    let network = |cfg: &TrainConfig| {
        let mut m = to_value(&cfg.model_config());
        if let Value::Object(o) = &mut m {
            o.remove("variant");
        }
        m
    };
    c.shapes("model", &network(old), &network(new));
    c.shapes("pose_net", &old.pose_net_config(), &new.pose_net_config());
    // Where the weights started.
    c.shapes_path("init", old.init.as_deref(), init.as_deref());
    c.shapes_path("pose_init", old.pose_init.as_deref(), pose_init.as_deref());

    // On which data: the prepared layout, the sequences held out of training (a set), the
    // network's input (structural sketch, fill, feature budget), crops, batches and augmentation
    // (batch `i` is a function of `(seed, i)`).
    c.shapes_path("data", Some(&old.data), Some(data));
    let sorted = |v: &[String]| {
        let mut v = v.to_vec();
        v.sort();
        v
    };
    c.shapes("validation_sequences", &sorted(&old.validation_sequences), &sorted(validation_sequences));
    c.shapes("mesh", &old.mesh, mesh);
    c.shapes("fill_mode", &old.fill_mode, fill_mode);
    c.shapes("budget", &old.budget, budget);
    c.shapes("crop", &old.crop, crop);
    c.shapes("batch_size", &old.batch_size, batch_size);
    c.shapes("augment", &old.augment, augment);
    c.shapes("authors_training_k_offset", &old.authors_training_k_offset, authors_training_k_offset);
    c.shapes("seed", &old.seed, seed);

    // The objective and the optimiser: losses and their weights, supervision, the poses the
    // photometric loss uses, Adam's constants and the per-module rate multipliers.
    c.shapes("loss", &old.loss, loss);
    c.shapes("supervision", &old.supervision, supervision);
    c.shapes("pose_source", &old.pose_source, pose_source);
    c.shapes("pose_pairs", &old.pose_pairs, pose_pairs);
    c.shapes("pose_input", &old.pose_input, pose_input);
    c.shapes("adam", &old.adam, adam);
    c.shapes("precision", &old.precision, precision);
    c.shapes("pose_lr_scale", &old.pose_lr_scale, pose_lr_scale);
    c.shapes("mdr_lr_scale", &old.mdr_lr_scale, mdr_lr_scale);
    // What a checkpoint's model.safetensors holds, and the average's memory of the steps taken.
    c.shapes("weight_average_decay", &old.weight_average_decay, weight_average_decay);

    // The learning-rate schedule: the steps already taken must have had the same rate; a
    // schedule that differs only from the checkpoint's step on continues the run.
    if (&old.lr_schedule, old.schedule_unit) != (&new.lr_schedule, new.schedule_unit) {
        match (0..step).find(|&s| old.lr_at(s, triplets) != new.lr_at(s, triplets)) {
            Some(s) => {
                let note = format!(
                    "step {}'s learning rate {} -> {}, before the checkpoint's step {step}",
                    s + 1,
                    old.lr_at(s, triplets),
                    new.lr_at(s, triplets)
                );
                let schedule = |cfg: &TrainConfig| (to_value(&cfg.lr_schedule), to_value(&cfg.schedule_unit));
                let ((ls, us), (ln, un)) = (schedule(old), schedule(new));
                diff("lr_schedule", &ls, &ln, Some(&note), &mut c.check.refused);
                diff("schedule_unit", &us, &un, Some(&note), &mut c.check.refused);
            }
            None => {
                c.free("lr_schedule", &old.lr_schedule, &new.lr_schedule);
                c.free("schedule_unit", &old.schedule_unit, &new.schedule_unit);
            }
        }
    }

    // The run's length: more steps continue it; fewer than it has done would leave weights
    // trained longer than train_config.json says.
    if (old.steps, old.epochs) != (new.steps, new.epochs) {
        let total = new.total_steps(triplets);
        let into = if total >= step { &mut c.check.accepted } else { &mut c.check.refused };
        let note = (total < step).then(|| match new.steps {
            Some(_) => format!("the checkpoint is at step {step}"),
            None => format!("{total} steps; the checkpoint is at step {step}"),
        });
        diff("steps", &to_value(&old.steps), &to_value(&new.steps), note.as_deref(), into);
        diff("epochs", &to_value(&old.epochs), &to_value(&new.epochs), note.as_deref(), into);
    }

    // Neither the weights nor the batches: validation (cadence, frames, the metric's range: only
    // val_log.jsonl sees them), checkpoint cadence, threads (batches do not depend on the
    // loader's), the device, the progress bar, free text and the run folder's own name (a moved
    // run).
    c.free("validate_every", &old.validate_every, validate_every);
    c.free("val_max_frames", &old.val_max_frames, val_max_frames);
    c.free("validate_at_start", &old.validate_at_start, validate_at_start);
    c.free("validation_start_step", &old.validation_start_step, validation_start_step);
    c.free("val_crop_margin", &old.val_crop_margin, val_crop_margin);
    c.free("metrics", &old.metrics, metrics);
    c.free("checkpoint_every", &old.checkpoint_every, checkpoint_every);
    c.free("threads", &old.threads, threads);
    c.free("loader_threads", &old.loader_threads, loader_threads);
    c.free("prefetch_batches", &old.prefetch_batches, prefetch_batches);
    c.free("device", &old.device, device);
    // Which cuDNN algorithms run: rounding, as the device and threads.
    c.free("deterministic", &old.deterministic, deterministic);
    c.free("progress", &old.progress, progress);
    c.free("comment", &old.comment, comment);
    c.free("out", &old.out, out);
    check
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> TrainConfig {
        serde_json::from_str(
            r#"{"data": "d", "variant": "P+L+M+R", "model_size": "tiny", "steps": 300, "batch_size": 4, "crop": [96, 128],
                "lr_schedule": [[0, 1e-3], [200, 5e-4]], "schedule_unit": "steps", "checkpoint_every": 100,
                "validate_every": 50, "seed": 0}"#,
        )
        .unwrap()
    }

    #[test]
    fn a_changed_loss_weight_and_variant_are_refused_with_their_values() {
        let old = config();
        let mut new = old.clone();
        new.variant = structmdc_models::Variant::P;
        new.loss.weights.w_s = 2.0;
        let c = check_resume(&old, &new, 300, 100);
        assert_eq!(describe(&c.refused), "variant P+L+M+R -> P, loss.weights.w_s 0.6 -> 2.0");
        assert!(c.accepted.is_empty());
    }

    #[test]
    fn the_tiny_network_spelt_out_is_the_tiny_network() {
        let old = config();
        let mut new = old.clone();
        new.model = Some(old.model_config());
        let c = check_resume(&old, &new, 300, 100);
        assert_eq!(c, ResumeCheck::default());
        new.model.as_mut().unwrap().encoder_image_filters[0] += 1;
        let c = check_resume(&old, &new, 300, 100);
        assert_eq!(c.refused.len(), 1);
        assert_eq!(c.refused[0].field, "model.encoder_image_filters");
    }

    #[test]
    fn the_schedule_may_change_only_after_the_checkpoints_step() {
        let old = config();
        let mut new = old.clone();
        new.lr_schedule = vec![[0.0, 1e-3], [200.0, 5e-4], [400.0, 1e-4]];
        new.steps = Some(600);
        let c = check_resume(&old, &new, 300, 100);
        assert!(c.refused.is_empty(), "{:?}", c.refused);
        assert_eq!(c.accepted.iter().map(|c| c.field.as_str()).collect::<Vec<_>>(), ["lr_schedule", "steps"]);
        // The boundary moved before step 300: step 201 was taken at 5e-4, now it would be 1e-3.
        new.lr_schedule = vec![[0.0, 1e-3], [250.0, 5e-4]];
        let c = check_resume(&old, &new, 300, 100);
        assert_eq!(c.refused.len(), 1);
        assert_eq!(c.refused[0].note.as_deref(), Some("step 201's learning rate 0.0005 -> 0.001, before the checkpoint's step 300"));
    }

    #[test]
    fn fewer_steps_than_done_are_refused_and_more_are_accepted() {
        let old = config();
        let mut new = old.clone();
        new.steps = Some(200);
        assert_eq!(describe(&check_resume(&old, &new, 300, 100).refused), "steps 300 -> 200 (the checkpoint is at step 300)");
        new.steps = None;
        new.epochs = Some(10.0); // 10 epochs of 100 triplets in batches of 4: 250 steps
        assert_eq!(
            describe(&check_resume(&old, &new, 300, 100).refused),
            "steps 300 -> none (250 steps; the checkpoint is at step 300), epochs none -> 10.0 (250 steps; the checkpoint is at step 300)"
        );
        new.epochs = Some(20.0); // 500 steps
        let c = check_resume(&old, &new, 300, 100);
        assert!(c.refused.is_empty());
        assert_eq!(describe(&c.accepted), "steps 300 -> none, epochs none -> 20.0");
    }
}
