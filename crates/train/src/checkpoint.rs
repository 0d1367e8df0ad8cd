//! Training checkpoints: `OUT/checkpoints/step-<N>/` plus an atomically replaced
//! `OUT/checkpoints/latest` pointer.
//!
//! A checkpoint folder holds the depth network (`model.safetensors` + `config.json`, written by
//! the models crate, so `structmdc eval` can load it as is), the pose network
//! (`pose_net.safetensors`, batch-norm statistics included), Adam's moments and step count
//! (`adam.safetensors`, see [`crate::adam`]) and `state.json` (step, seed, the loader's next
//! batch, the training configuration).
//!
//! Atomicity: the files are written into a hidden `.step-<N>.partial-<pid>` folder, flushed to
//! disk, and the folder is renamed to `step-<N>` in one step; only then is `latest` replaced (temp
//! file + rename). A run killed at any moment leaves either no `step-<N>` or a complete one, and
//! `latest` always names a complete folder. Stale partial folders are removed on the next save.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use structmdc_models::{load_var_store_checked, save_checkpoint, save_var_store, ModelConfig, PoseNetConfig};
use tch::nn::VarStore;

use crate::adam::Adam;
use crate::average::WeightAverage;
use crate::config::TrainConfig;
use crate::error::{Result, TrainError};

pub const CHECKPOINTS_DIR: &str = "checkpoints";
pub const LATEST_FILE: &str = "latest";
pub const POSE_NET_FILE: &str = "pose_net.safetensors";
pub const ADAM_FILE: &str = "adam.safetensors";
/// The weights the optimiser steps, when `model.safetensors` holds their average
/// ([`crate::average`]).
pub const RAW_MODEL_FILE: &str = "model_raw.safetensors";
pub const STATE_FILE: &str = structmdc_infer::TRAINING_STATE_FILE;

/// `state.json` of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Optimiser steps done.
    pub step: u64,
    /// The loader's next batch index (the loader's whole random state, with `seed`).
    pub next_batch: u64,
    pub seed: u64,
    pub model: ModelConfig,
    pub pose_net: PoseNetConfig,
    pub config: TrainConfig,
}

/// The folder of step `step`'s checkpoint.
pub fn checkpoint_dir(out: &Path, step: u64) -> PathBuf {
    out.join(CHECKPOINTS_DIR).join(format!("step-{step}"))
}

fn sync_file(path: &Path) -> Result<()> {
    std::fs::File::open(path).and_then(|f| f.sync_all()).map_err(|e| TrainError::io(path, e))
}

/// Writes a checkpoint of step `state.step` atomically and points `latest` at it. With a weight
/// average, `model.safetensors` holds the average and [`RAW_MODEL_FILE`] the raw weights.
pub fn save_training_checkpoint(
    out: &Path,
    state: &TrainState,
    model_vs: &VarStore,
    pose_vs: &VarStore,
    adam: &Adam,
    average: Option<&mut WeightAverage>,
) -> Result<PathBuf> {
    let root = out.join(CHECKPOINTS_DIR);
    std::fs::create_dir_all(&root).map_err(|e| TrainError::io(&root, e))?;
    recover_checkpoints(out)?;
    let name = format!("step-{}", state.step);
    let partial = root.join(format!(".{name}.partial-{}", std::process::id()));
    std::fs::create_dir_all(&partial).map_err(|e| TrainError::io(&partial, e))?;
    let mut written = Vec::new();
    let files = match average {
        None => save_checkpoint(&partial, model_vs, &state.model)?,
        Some(avg) => {
            save_var_store(&partial.join(RAW_MODEL_FILE), model_vs)?;
            written.push(partial.join(RAW_MODEL_FILE));
            avg.with_average_in(model_vs, || save_checkpoint(&partial, model_vs, &state.model))?
        }
    };
    save_var_store(&partial.join(POSE_NET_FILE), pose_vs)?;
    adam.save(&partial.join(ADAM_FILE))?;
    let state_path = partial.join(STATE_FILE);
    let json = serde_json::to_string_pretty(state).map_err(|e| TrainError::checkpoint(&state_path, e))?;
    std::fs::write(&state_path, json + "\n").map_err(|e| TrainError::io(&state_path, e))?;
    for f in
        [&files.weights, &files.config, &partial.join(POSE_NET_FILE), &partial.join(ADAM_FILE), &state_path].into_iter().chain(&written)
    {
        sync_file(f)?;
    }
    let dest = root.join(&name);
    if dest.exists() {
        // A complete checkpoint of the same step from an earlier (interrupted) run: replace it.
        let old = root.join(format!(".{name}.partial-old-{}", std::process::id()));
        std::fs::rename(&dest, &old).map_err(|e| TrainError::io(&dest, e))?;
        std::fs::rename(&partial, &dest).map_err(|e| TrainError::io(&dest, e))?;
        let _ = std::fs::remove_dir_all(&old);
    } else {
        std::fs::rename(&partial, &dest).map_err(|e| TrainError::io(&dest, e))?;
    }
    std::fs::File::open(&root).and_then(|d| d.sync_all()).map_err(|e| TrainError::io(&root, e))?;
    structmdc_features::atomic_write_bytes(root.join(LATEST_FILE), format!("{name}\n").as_bytes())?;
    Ok(dest)
}

/// What a hidden folder of `checkpoints/` is, from its name: `.step-<N>.partial-<pid>` (a save in
/// progress) or `.step-<N>.partial-old-<pid>` (a complete checkpoint being replaced). Anything else
/// is not ours and is left alone.
fn parse_partial(name: &str) -> Option<(u64, bool, u32)> {
    let rest = name.strip_prefix(".step-")?;
    let (step, rest) = rest.split_once(".partial-")?;
    let step = step.parse().ok()?;
    let (old, pid) = match rest.strip_prefix("old-") {
        Some(pid) => (true, pid),
        None => (false, rest),
    };
    Some((step, old, pid.parse().ok()?))
}

/// Whether a process of this id is running (a save of another live process must not be touched).
fn process_alive(pid: u32) -> bool {
    pid != std::process::id() && Path::new("/proc").join(pid.to_string()).exists()
}

/// Repairs what a save killed half-way leaves: a replaced checkpoint whose replacement never
/// arrived is put back as `step-<N>`; our own unfinished saves are removed. Folders of live
/// processes and names that are not ours are left alone.
pub fn recover_checkpoints(out: &Path) -> Result<()> {
    let root = out.join(CHECKPOINTS_DIR);
    let entries = match std::fs::read_dir(&root) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(TrainError::io(&root, e)),
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((step, old, pid)) = parse_partial(&name) else { continue };
        if process_alive(pid) {
            continue;
        }
        let dest = root.join(format!("step-{step}"));
        if old && !dest.exists() {
            std::fs::rename(e.path(), &dest).map_err(|err| TrainError::io(&dest, err))?;
        } else {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
    Ok(())
}

/// The checkpoint `latest` points at, if any.
pub fn latest_checkpoint(out: &Path) -> Result<Option<PathBuf>> {
    recover_checkpoints(out)?;
    let root = out.join(CHECKPOINTS_DIR);
    let latest = root.join(LATEST_FILE);
    match std::fs::read_to_string(&latest) {
        Ok(text) => {
            let name = text.trim();
            if !name.starts_with("step-") || name.contains('/') {
                return Err(TrainError::checkpoint(&latest, format!("does not name a step folder: {name:?}")));
            }
            Ok(Some(root.join(name)))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(TrainError::io(&latest, e)),
    }
}

/// Every complete `step-<N>` folder, by step.
pub fn list_checkpoints(out: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let root = out.join(CHECKPOINTS_DIR);
    let mut v = Vec::new();
    let entries = match std::fs::read_dir(&root) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(v),
        Err(e) => return Err(TrainError::io(&root, e)),
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(step) = name.strip_prefix("step-").and_then(|s| s.parse::<u64>().ok()) {
            v.push((step, e.path()));
        }
    }
    v.sort();
    Ok(v)
}

/// Reads `state.json` of a checkpoint folder.
pub fn read_state(dir: &Path) -> Result<TrainState> {
    let path = dir.join(STATE_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| TrainError::io(&path, e))?;
    serde_json::from_str(&text).map_err(|e| TrainError::checkpoint(&path, e))
}

/// Loads a checkpoint into existing var stores and optimiser (names and shapes checked; the
/// configurations must be those of the run). With a weight average, the store gets the raw
/// weights and the average the checkpoint's `model.safetensors`. Returns its state.
pub fn load_training_checkpoint(
    dir: &Path,
    model_vs: &mut VarStore,
    pose_vs: &mut VarStore,
    adam: &mut Adam,
    expect_model: &ModelConfig,
    average: Option<&mut WeightAverage>,
) -> Result<TrainState> {
    let state = read_state(dir)?;
    if &state.model != expect_model {
        return Err(TrainError::checkpoint(dir, "its model configuration differs from this run's"));
    }
    let cfg = structmdc_models::read_checkpoint_config(dir)?;
    if &cfg != expect_model {
        return Err(TrainError::checkpoint(dir, "config.json differs from state.json"));
    }
    load_var_store_checked(model_vs, &structmdc_models::weights_path(dir)?, expect_model.variant.name())?;
    let raw = dir.join(RAW_MODEL_FILE);
    match average {
        Some(avg) => {
            if !raw.is_file() {
                return Err(TrainError::checkpoint(dir, format!("the run averages its weights but {RAW_MODEL_FILE} is missing")));
            }
            avg.set_from(model_vs);
            load_var_store_checked(model_vs, &raw, expect_model.variant.name())?;
        }
        None if raw.is_file() => {
            return Err(TrainError::checkpoint(dir, format!("{RAW_MODEL_FILE} is there but the run does not average its weights")));
        }
        None => {}
    }
    load_var_store_checked(pose_vs, &dir.join(POSE_NET_FILE), "pose net")?;
    adam.load(&dir.join(ADAM_FILE))?;
    if adam.step_count() != state.step {
        return Err(TrainError::checkpoint(dir, format!("optimiser step {} but state step {}", adam.step_count(), state.step)));
    }
    Ok(state)
}

/// Loads everything in a checkpoint into fresh networks on the CPU: `Ok` means it is complete
/// and consistent (used to check that no checkpoint is corrupt).
pub fn verify_checkpoint(dir: &Path) -> Result<TrainState> {
    let state = read_state(dir)?;
    let mut model_vs = VarStore::new(tch::Device::Cpu);
    let _model = structmdc_models::DepthCompletionModel::try_new(&model_vs.root(), &state.model)?;
    let mut pose_vs = VarStore::new(tch::Device::Cpu);
    let _pose = structmdc_models::PoseNet::new(&pose_vs.root(), &state.pose_net);
    let mut adam = Adam::new(&[("model.", &model_vs), ("pose_net.", &pose_vs)], state.config.adam);
    let model = state.model.clone();
    let mut average = state.config.weight_average_decay.map(|d| WeightAverage::new(&model_vs, d));
    load_training_checkpoint(dir, &mut model_vs, &mut pose_vs, &mut adam, &model, average.as_mut())
}

/// The pose network's configuration of an `--init` folder: `pose_net.json` (an import) or the
/// `state.json` of a training checkpoint; `None` when the folder has no pose network.
pub fn init_pose_config(dir: &Path) -> Result<Option<PoseNetConfig>> {
    if !dir.join(POSE_NET_FILE).is_file() {
        return Ok(None);
    }
    let json = dir.join(structmdc_models::POSE_NET_CONFIG_FILE);
    if json.is_file() {
        let text = std::fs::read_to_string(&json).map_err(|e| TrainError::io(&json, e))?;
        let cfg = serde_json::from_str(&text).map_err(|e| TrainError::checkpoint(&json, e.to_string()))?;
        return Ok(Some(cfg));
    }
    if dir.join(STATE_FILE).is_file() {
        return Ok(Some(read_state(dir)?.pose_net));
    }
    Err(TrainError::checkpoint(dir, "pose_net.safetensors without pose_net.json or state.json: its configuration is unknown"))
}

/// Loads the weights of an `--init` folder: the depth network always, the pose network when the
/// folder has one (names and shapes checked).
pub fn load_init_weights(dir: &Path, model_vs: &mut VarStore, pose_vs: &mut VarStore, model: &ModelConfig) -> Result<bool> {
    load_var_store_checked(model_vs, &structmdc_models::weights_path(dir)?, model.variant.name())?;
    let pose = dir.join(POSE_NET_FILE);
    if pose.is_file() {
        load_var_store_checked(pose_vs, &pose, "pose net")?;
        return Ok(true);
    }
    Ok(false)
}
