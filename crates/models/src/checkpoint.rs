//! Checkpoints: `<name>.safetensors` (written by `VarStore::save`, which picks the format from the
//! extension) plus `config.json` in the same folder, both written to a temporary file and renamed.
//! Loading checks every variable name and shape against the configured network before copying
//! anything, so a checkpoint never loads partially.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use tch::nn::VarStore;
use tch::{Device, Tensor};

use crate::config::ModelConfig;
use crate::error::{CheckpointMismatch, ModelError, ShapeMismatch};
use crate::model::DepthCompletionModel;

/// The name of the configuration file next to the weights.
pub const CONFIG_FILE: &str = "config.json";

/// Where a checkpoint went.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct CheckpointFiles {
    pub weights: PathBuf,
    pub config: PathBuf,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |source| ModelError::Io { path: path.to_path_buf(), source }
}

/// A temporary sibling of `path` that keeps its extension (VarStore picks the format by extension).
fn temp_sibling(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}{ext}", std::process::id()))
}

/// The weights file for `path`: a `.safetensors` file as given, or `<dir>/model.safetensors` for a
/// folder (an existing one, or a path without extension).
pub fn weights_path(path: &Path) -> Result<PathBuf, ModelError> {
    if path.is_dir() || path.extension().is_none() {
        return Ok(path.join("model.safetensors"));
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some("safetensors") => Ok(path.to_path_buf()),
        _ => Err(ModelError::NotSafetensors { path: path.to_path_buf() }),
    }
}

/// Saves every variable of `vs` to a `.safetensors` file atomically (temp file + rename).
pub fn save_var_store(path: &Path, vs: &VarStore) -> Result<(), ModelError> {
    if path.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        return Err(ModelError::NotSafetensors { path: path.to_path_buf() });
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let tmp = temp_sibling(path);
    if let Err(source) = vs.save(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(ModelError::Torch { path: path.to_path_buf(), source });
    }
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// Writes the weights of `vs` to `path` (a `.safetensors` file, or a folder: `model.safetensors`) and
/// `cfg` to `config.json` beside it, each atomically.
pub fn save_checkpoint(path: &Path, vs: &VarStore, cfg: &ModelConfig) -> Result<CheckpointFiles, ModelError> {
    let weights = weights_path(path)?;
    save_var_store(&weights, vs)?;
    let config = weights.with_file_name(CONFIG_FILE);
    let json = serde_json::to_string_pretty(cfg).map_err(|source| ModelError::ConfigJson { path: config.clone(), source })?;
    let tmp = temp_sibling(&config);
    std::fs::write(&tmp, json + "\n").map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, &config).map_err(io_err(&config))?;
    Ok(CheckpointFiles { weights, config })
}

/// Reads `config.json` next to the weights at `path`.
pub fn read_checkpoint_config(path: &Path) -> Result<ModelConfig, ModelError> {
    let config = weights_path(path)?.with_file_name(CONFIG_FILE);
    let text = std::fs::read_to_string(&config).map_err(io_err(&config))?;
    let cfg: ModelConfig = serde_json::from_str(&text).map_err(|source| ModelError::ConfigJson { path: config.clone(), source })?;
    cfg.validate().map_err(|e| ModelError::InvalidConfig(format!("{}: {e}", config.display())))?;
    Ok(cfg)
}

/// Compares named tensors from a file with the variables of `vs`.
pub fn compare_with_var_store(vs: &VarStore, file: &[(String, Tensor)]) -> CheckpointMismatch {
    let vars = vs.variables();
    let in_file: HashSet<&str> = file.iter().map(|(n, _)| n.as_str()).collect();
    let mut m = CheckpointMismatch::default();
    for (name, t) in file {
        match vars.get(name) {
            None => m.unexpected.push(name.clone()),
            Some(v) if v.size() != t.size() => m.mis_shaped.push(ShapeMismatch { name: name.clone(), expected: v.size(), found: t.size() }),
            Some(_) => {}
        }
    }
    m.missing = vars.keys().filter(|n| !in_file.contains(n.as_str())).cloned().collect();
    m.missing.sort();
    m.unexpected.sort();
    m.mis_shaped.sort_by(|a, b| a.name.cmp(&b.name));
    m
}

/// Refuses weights of another dtype than the network's and weights that are NaN or infinite: a
/// diverged run's checkpoint must not load silently.
fn check_weights(vs: &VarStore, file: &[(String, Tensor)], path: &Path) -> Result<(), ModelError> {
    let vars = vs.variables();
    for (name, t) in file {
        let want = vars[name].kind();
        if t.kind() != want {
            return Err(ModelError::BadWeights {
                path: path.to_path_buf(),
                name: name.clone(),
                problem: format!("dtype {:?}, the network's is {want:?}", t.kind()),
            });
        }
        let bad = t.isfinite().logical_not().sum(tch::Kind::Int64).int64_value(&[]);
        if bad > 0 {
            return Err(ModelError::BadWeights {
                path: path.to_path_buf(),
                name: name.clone(),
                problem: format!("{bad} NaN or infinite value(s)"),
            });
        }
    }
    Ok(())
}

/// Loads a `.safetensors` file into `vs` after checking that names and shapes match exactly;
/// on any mismatch nothing is copied and the error lists every missing, unexpected and mis-shaped
/// variable. `label` names the configuration in the message.
pub fn load_var_store_checked(vs: &mut VarStore, path: &Path, label: &str) -> Result<(), ModelError> {
    let file = Tensor::read_safetensors(path).map_err(|source| ModelError::Torch { path: path.to_path_buf(), source })?;
    let mismatch = compare_with_var_store(vs, &file);
    if !mismatch.is_empty() {
        return Err(ModelError::CheckpointMismatch { path: path.to_path_buf(), variant: label.to_string(), mismatch });
    }
    check_weights(vs, &file, path)?;
    let vars = vs.variables();
    tch::no_grad(|| -> Result<(), ModelError> {
        for (name, t) in &file {
            let mut v = vars[name].shallow_clone();
            let src = t.to_kind(v.kind()).to_device(v.device());
            v.f_copy_(&src).map_err(|source| ModelError::Torch { path: path.to_path_buf(), source })?;
        }
        Ok(())
    })
}

/// Builds the network described by `cfg` on `device` and loads the weights at `path` into it
/// (checked: see [`load_var_store_checked`]). Ignores any `config.json` on disk.
pub fn load_checkpoint_with_config(path: &Path, cfg: &ModelConfig, device: Device) -> Result<(VarStore, DepthCompletionModel), ModelError> {
    let weights = weights_path(path)?;
    let mut vs = VarStore::new(device);
    let model = DepthCompletionModel::try_new(&vs.root(), cfg)?;
    load_var_store_checked(&mut vs, &weights, cfg.variant.name())?;
    Ok((vs, model))
}

/// Loads a checkpoint written by [`save_checkpoint`]: reads `config.json`, builds that network on
/// `device`, checks and loads the weights.
pub fn load_checkpoint(path: &Path, device: Device) -> Result<(VarStore, ModelConfig, DepthCompletionModel), ModelError> {
    let cfg = read_checkpoint_config(path)?;
    let (vs, model) = load_checkpoint_with_config(path, &cfg, device)?;
    Ok((vs, cfg, model))
}
