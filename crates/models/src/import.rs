//! The authors' released PyTorch checkpoints as networks of ours.
//!
//! Struct-MDC's `depth_model-*.pth` holds `mesh_depth_refine_state_dict` (older files:
//! `refine_mesh_depth_state_dict`), `encoder_state_dict` and `decoder_state_dict`; KBNet's holds
//! `sparse_to_dense_pool_state_dict` instead of the first; a pose file holds `encoder_state_dict`
//! and `decoder_state_dict` of the ResNet-18 pose network. Tensor names may carry DataParallel's
//! `module.` prefix. `train_step` is reported and `optimizer_state_dict` read past.
//!
//! Widths are inferred from the tensor shapes (the authors pass them as flags). Pool kernel sizes
//! have no weights, so they cannot be: they come from [`ImportOptions`] (defaults: the authors' VOID
//! scripts) and only their number is checked against the first pool convolution. Every tensor's
//! shape is checked, missing and unexpected names are listed, and tensors the authors build but
//! never use in `forward` (KBNet's level-3 image convolution, the pose net's projections where the
//! shape does not change) are reported as skipped. The imported network uses the authors'
//! intrinsics scaling ([`IntrinsicsScaling::HalfResolution`]), which their weights were trained with.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;
use structmdc_pth::{PthError, Value};
use tch::nn::VarStore;
use tch::{Device, Tensor};

use crate::config::{IntrinsicsScaling, ModelConfig, PoseNetConfig, Variant};
use crate::model::{DepthCompletionModel, DECODER_PREFIX, ENCODER_PREFIX, MDR_PREFIX, POOL_PREFIX};
use crate::pose::PoseNet;

/// Whose code wrote the depth checkpoint (`--from`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AuthorsModel {
    /// `url-kaist/Struct-MDC`: MDR + KBNet encoder/decoder (our P+L+M+R).
    StructMdc,
    /// `alexklwong/calibrated-backprojection-network`: sparse-to-dense pool + encoder/decoder (our P).
    Kbnet,
}

impl AuthorsModel {
    pub fn name(self) -> &'static str {
        match self {
            AuthorsModel::StructMdc => "struct-mdc",
            AuthorsModel::Kbnet => "kbnet",
        }
    }
}

impl std::str::FromStr for AuthorsModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "struct-mdc" | "structmdc" => Ok(AuthorsModel::StructMdc),
            "kbnet" => Ok(AuthorsModel::Kbnet),
            _ => Err(format!("unknown source {s:?}: expected struct-mdc or kbnet")),
        }
    }
}

/// What an import needs besides the file: what the shapes cannot say.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    /// KBNet's min-pool kernel sizes (no weights: not in the file). Authors' VOID scripts: [15, 17].
    pub min_pool_sizes: Vec<i64>,
    /// KBNet's max-pool kernel sizes. Authors' VOID scripts: [23, 27, 29].
    pub max_pool_sizes: Vec<i64>,
    /// Output depth range (`min_predict_depth`, `max_predict_depth` of the authors' run scripts).
    pub d_min: f64,
    pub d_max: f64,
}

impl ImportOptions {
    /// The authors' run scripts' values for a data set (`void`, `nyu`, `plad`).
    pub fn for_dataset(dataset: &str) -> Result<Self, ImportError> {
        // Pool sizes: KBNet's run_kbnet_*.sh; depth range: Struct-MDC's run_{void,nyu,plad}.sh and
        // train_*.sh, which all use min_predict_depth 0.1 and max_predict_depth 8.0.
        let (d_min, d_max) = match dataset {
            "void" | "nyu" | "nyuv2" | "plad" => (0.1, 8.0),
            other => return Err(ImportError::Options(format!("unknown data set {other:?}: expected void, nyu or plad"))),
        };
        Ok(ImportOptions { min_pool_sizes: vec![15, 17], max_pool_sizes: vec![23, 27, 29], d_min, d_max })
    }
}

/// Why an import failed. Nothing is written when it does.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The file is not a readable PyTorch checkpoint (the message names the file; not chained as
    /// a source, which would print the reason twice).
    #[error("{error}")]
    Read { path: PathBuf, error: PthError },
    #[error("{path}: {message}")]
    Layout { path: PathBuf, message: String },
    #[error("{path}: the weights do not fit the {what}: {problems}")]
    Mismatch { path: PathBuf, what: String, problems: String },
    #[error("invalid import options: {0}")]
    Options(String),
    #[error(transparent)]
    Model(#[from] crate::error::ModelError),
    #[error("{path}: {source}")]
    Torch { path: PathBuf, source: tch::TchError },
}

/// One tensor of a state dict, as f32, with the authors' (prefix-free) name.
#[derive(Debug, Clone)]
struct AuthorsTensor {
    shape: Vec<i64>,
    data: Vec<f32>,
}

type StateDict = BTreeMap<String, AuthorsTensor>;

/// A skipped tensor: in the file, never used by the authors' forward.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Skipped {
    pub name: String,
    pub parameters: i64,
    pub why: &'static str,
}

/// What an import found and did; `Display` is the report `structmdc import` prints.
#[derive(Debug, Clone, Serialize)]
pub struct ImportReport {
    pub file: PathBuf,
    pub from: AuthorsModel,
    pub variant: Variant,
    pub config: ModelConfig,
    pub train_step: Option<i64>,
    /// Top-level entries read past (`optimizer_state_dict`).
    pub ignored_entries: Vec<String>,
    /// Tensors copied into our network.
    pub tensors_loaded: usize,
    /// Parameters of our network.
    pub parameters_ours: i64,
    /// Parameters in the file's state dicts (the authors' count, unused weights included).
    pub parameters_authors: i64,
    pub skipped: Vec<Skipped>,
    pub pose: Option<PoseImportReport>,
}

/// The pose part of an import.
#[derive(Debug, Clone, Serialize)]
pub struct PoseImportReport {
    pub file: PathBuf,
    pub config: PoseNetConfig,
    pub train_step: Option<i64>,
    pub tensors_loaded: usize,
    pub parameters_ours: i64,
    pub parameters_authors: i64,
    pub skipped: Vec<Skipped>,
}

fn write_skipped(f: &mut fmt::Formatter<'_>, skipped: &[Skipped]) -> fmt::Result {
    if skipped.is_empty() {
        return Ok(());
    }
    let total: i64 = skipped.iter().map(|s| s.parameters).sum();
    writeln!(f, "  skipped {} tensor(s), {total} parameters, never used by the authors' forward:", skipped.len())?;
    for s in skipped {
        writeln!(f, "    {} ({} parameters: {})", s.name, s.parameters, s.why)?;
    }
    Ok(())
}

impl fmt::Display for ImportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.config;
        writeln!(f, "{}: {} depth checkpoint -> variant {}", self.file.display(), self.from.name(), self.variant)?;
        match self.train_step {
            Some(s) => writeln!(f, "  train_step {s}")?,
            None => writeln!(f, "  no train_step")?,
        }
        if !self.ignored_entries.is_empty() {
            writeln!(f, "  read past: {}", self.ignored_entries.join(", "))?;
        }
        if self.variant.uses_mdr() {
            writeln!(f, "  MDR filters n = {}", c.front_end_channels)?;
        } else {
            writeln!(
                f,
                "  sparse-to-dense pool: min {:?}, max {:?}, {} 1x1 convolutions of {} filters",
                c.min_pool_sizes, c.max_pool_sizes, c.n_pool_convs, c.front_end_channels
            )?;
        }
        writeln!(f, "  encoder image {:?}, depth {:?}; decoder {:?}", c.encoder_image_filters, c.encoder_depth_filters, c.decoder_filters)?;
        let scaling = match c.intrinsics_scaling {
            IntrinsicsScaling::HalfResolution => "half-resolution K at every level (the authors' code)",
            IntrinsicsScaling::PerLevel => "per level",
        };
        writeln!(f, "  depth range {} .. {} m; intrinsics scaling: {scaling}", c.d_min, c.d_max)?;
        writeln!(
            f,
            "  {} tensors loaded; parameters: ours {}, the authors' {} (with unused weights)",
            self.tensors_loaded, self.parameters_ours, self.parameters_authors
        )?;
        write_skipped(f, &self.skipped)?;
        if let Some(p) = &self.pose {
            writeln!(f, "{}: pose network, ResNet-18 {:?}", p.file.display(), p.config.encoder_filters)?;
            if let Some(s) = p.train_step {
                writeln!(f, "  train_step {s}")?;
            }
            writeln!(
                f,
                "  {} tensors loaded; parameters: ours {}, the authors' {} (with unused weights)",
                p.tensors_loaded, p.parameters_ours, p.parameters_authors
            )?;
            write_skipped(f, &p.skipped)?;
        }
        Ok(())
    }
}

/// A read checkpoint: its top-level dictionary.
struct AuthorsFile {
    path: PathBuf,
    entries: Vec<(String, Value)>,
}

impl AuthorsFile {
    fn read(path: &Path) -> Result<Self, ImportError> {
        let value = structmdc_pth::load(path).map_err(|error| ImportError::Read { path: path.to_path_buf(), error })?;
        let layout = |message: String| ImportError::Layout { path: path.to_path_buf(), message };
        let Value::Dict(items) = value else {
            return Err(layout("the file holds no dictionary (not a checkpoint written by the authors' save_model)".into()));
        };
        let mut entries = Vec::with_capacity(items.len());
        for (k, v) in items {
            match k {
                Value::Str(k) => entries.push((k, v)),
                other => return Err(layout(format!("top-level key {other:?} is not a string"))),
            }
        }
        Ok(AuthorsFile { path: path.to_path_buf(), entries })
    }

    fn keys(&self) -> Vec<&str> {
        self.entries.iter().map(|(k, _)| k.as_str()).collect()
    }

    fn has(&self, key: &str) -> bool {
        self.entries.iter().any(|(k, _)| k == key)
    }

    fn train_step(&self) -> Option<i64> {
        self.entries.iter().find(|(k, _)| k == "train_step").and_then(|(_, v)| match v {
            Value::Int(i) => Some(*i),
            _ => None,
        })
    }

    fn layout(&self, message: String) -> ImportError {
        ImportError::Layout { path: self.path.clone(), message }
    }

    /// The state dict under `key`, `module.` prefixes removed, every tensor as f32.
    fn state_dict(&self, key: &str) -> Result<StateDict, ImportError> {
        let (_, value) = self
            .entries
            .iter()
            .find(|(k, _)| k == key)
            .ok_or_else(|| self.layout(format!("no {key} (entries: {})", self.keys().join(", "))))?;
        let Value::Dict(items) = value else {
            return Err(self.layout(format!("{key} is not a dictionary")));
        };
        let mut out = StateDict::new();
        for (name, t) in items {
            let Value::Str(name) = name else {
                return Err(self.layout(format!("{key}: a tensor name is not a string")));
            };
            let Value::Tensor(t) = t else {
                return Err(self.layout(format!("{key}.{name} is not a tensor")));
            };
            let stripped = name.strip_prefix("module.").unwrap_or(name).to_string();
            if stripped.ends_with("num_batches_tracked") {
                continue; // a counter of BatchNorm, not a weight; our batch norm has none
            }
            if !t.dtype().is_float() {
                return Err(self.layout(format!("{key}.{name} has dtype {}, expected a float type", t.dtype().name())));
            }
            let shape = t.shape().iter().map(|&d| d as i64).collect();
            out.insert(stripped, AuthorsTensor { shape, data: t.to_f32_vec() });
        }
        Ok(out)
    }
}

fn numel(shape: &[i64]) -> i64 {
    shape.iter().product()
}

/// A tensor's shape by name, or a layout error naming it.
fn shape_of<'a>(file: &AuthorsFile, dict: &'a StateDict, key: &str, name: &str) -> Result<&'a [i64], ImportError> {
    match dict.get(name) {
        Some(t) if t.shape.len() == 4 => Ok(&t.shape),
        Some(t) => Err(file.layout(format!("{key}: {name} has shape {:?}, expected a 4-d convolution weight", t.shape))),
        None => Err(file.layout(format!("{key}: no tensor {name} (is this a {} checkpoint of another version?)", key))),
    }
}

/// Our variable name for each of the authors' depth-network tensors (`None`: not ours, see
/// `unused_depth`).
fn our_depth_name(dict: &str, name: &str) -> Option<String> {
    let w = name.strip_suffix(".weight")?;
    let ours = match dict {
        "pool" => match w {
            "conv.conv" => "conv".to_string(),
            _ => {
                let i = w.strip_prefix("pool_convs.")?.strip_suffix(".conv")?;
                format!("pool_conv{}", i.parse::<usize>().ok()?)
            }
        },
        "mdr" => {
            let layer = w.strip_suffix(".conv")?;
            match layer {
                "conv_img" => "conv_image".to_string(),
                "conv_depth1" | "conv_depth2" | "conv_pool1" | "conv_pool2" | "conv_pool3" | "conv_pool4" | "conv_pool5" | "conv_last1"
                | "conv_last2" | "conv_last3" => layer.to_string(),
                _ => return None,
            }
        }
        "encoder" => match w {
            "conv0_image.conv" => "stem_image".into(),
            "conv0_depth.conv" => "stem_depth".into(),
            "conv5_image.conv_block.0.conv" => "level4.conv_image".into(),
            "conv5_depth.conv_block.0.conv" => "level4.conv_depth".into(),
            _ => {
                let rest = w.strip_prefix("calibrated_backprojection")?;
                let (n, part) = rest.split_once('.')?;
                let level = n.parse::<usize>().ok()?.checked_sub(1).filter(|&l| l < 4)?;
                let part = match part {
                    "conv_image.conv_block.0.conv" if level < 3 => "conv_image",
                    "conv_depth.conv_block.0.conv" => "conv_depth",
                    "proj_depth.conv" => "proj_depth",
                    "conv_fused.conv" => "conv_fused",
                    _ => return None,
                };
                format!("level{level}.{part}")
            }
        },
        "decoder" => match w {
            "output0.conv" => "output".into(),
            _ => {
                let rest = w.strip_prefix("deconv")?;
                let (i, part) = rest.split_once('.')?;
                let i = i.parse::<usize>().ok().filter(|&i| i < 5)?;
                let part = match part {
                    "deconv.conv.conv" => "up_conv",
                    "conv.conv" => "conv",
                    _ => return None,
                };
                format!("block{i}.{part}")
            }
        },
        _ => return None,
    };
    let prefix = match dict {
        "pool" => POOL_PREFIX,
        "mdr" => MDR_PREFIX,
        "encoder" => ENCODER_PREFIX,
        _ => DECODER_PREFIX,
    };
    Some(format!("{prefix}.{ours}.weight"))
}

/// Tensors the authors' depth networks build and never read: why, or `None`.
fn unused_depth(dict: &str, name: &str) -> Option<&'static str> {
    (dict == "encoder" && name == "calibrated_backprojection4.conv_image.conv_block.0.conv.weight")
        .then_some("level-3 image convolution: level 4 reads the fused features")
}

/// A tensor of the file with our variable name and the file's (`<state dict>.<name>`).
type Mapped<'a> = (String, String, &'a AuthorsTensor);

/// Copies mapped tensors into `vs` after checking that they cover it exactly.
fn copy_into(vs: &VarStore, file: &Path, what: &str, tensors: &[Mapped<'_>]) -> Result<(), ImportError> {
    let vars = vs.variables();
    let mut problems = Vec::new();
    let given: BTreeSet<&str> = tensors.iter().map(|(n, _, _)| n.as_str()).collect();
    let missing: Vec<&String> = vars.keys().filter(|k| !given.contains(k.as_str())).collect();
    if !missing.is_empty() {
        let mut m: Vec<_> = missing.iter().map(|s| s.as_str()).collect();
        m.sort();
        problems.push(format!("{} of our variables have no tensor in the file: {}", m.len(), m.join(", ")));
    }
    for (name, theirs, t) in tensors {
        match vars.get(name) {
            None => problems.push(format!("{theirs} (our {name}) is not a variable of ours")),
            Some(v) if v.size() != t.shape => problems.push(format!(
                "{theirs} (our {name}): shape {:?} in the file, {:?} for the widths the other tensors give",
                t.shape,
                v.size()
            )),
            Some(_) => {}
        }
    }
    if !problems.is_empty() {
        return Err(ImportError::Mismatch { path: file.to_path_buf(), what: what.to_string(), problems: problems.join("; ") });
    }
    tch::no_grad(|| -> Result<(), ImportError> {
        for (name, _, t) in tensors {
            let mut v = vars[name].shallow_clone();
            let src = Tensor::from_slice(&t.data).view(t.shape.as_slice()).to_kind(v.kind()).to_device(v.device());
            v.f_copy_(&src).map_err(|source| ImportError::Torch { path: file.to_path_buf(), source })?;
        }
        Ok(())
    })
}

fn count_parameters(vs: &VarStore, skip_buffers: bool) -> i64 {
    vs.variables()
        .iter()
        .filter(|(name, _)| !(skip_buffers && (name.ends_with("running_mean") || name.ends_with("running_var"))))
        .map(|(_, t)| numel(&t.size()))
        .sum()
}

fn dict_parameters(dicts: &[&StateDict]) -> i64 {
    dicts
        .iter()
        .flat_map(|d| d.iter())
        .filter(|(name, _)| !(name.ends_with("running_mean") || name.ends_with("running_var")))
        .map(|(_, t)| numel(&t.shape))
        .sum()
}

/// Maps every tensor of the named state dicts, collecting unexpected names and skipped tensors.
fn map_depth_tensors<'a>(
    file: &AuthorsFile,
    dicts: &[(&str, &str, &'a StateDict)],
) -> Result<(Vec<Mapped<'a>>, Vec<Skipped>), ImportError> {
    let mut mapped = Vec::new();
    let mut skipped = Vec::new();
    let mut unexpected = Vec::new();
    for (kind, key, dict) in dicts {
        for (name, t) in dict.iter() {
            if let Some(why) = unused_depth(kind, name) {
                skipped.push(Skipped { name: format!("{key}.{name}"), parameters: numel(&t.shape), why });
            } else if let Some(ours) = our_depth_name(kind, name) {
                mapped.push((ours, format!("{key}.{name}"), t));
            } else {
                unexpected.push(format!("{key}.{name}"));
            }
        }
    }
    if !unexpected.is_empty() {
        return Err(ImportError::Mismatch {
            path: file.path.clone(),
            what: "authors' network".into(),
            problems: format!("{} unexpected tensor(s): {}", unexpected.len(), unexpected.join(", ")),
        });
    }
    Ok((mapped, skipped))
}

/// The configuration the file's shapes describe.
fn infer_depth_config(
    file: &AuthorsFile,
    from: AuthorsModel,
    front: &StateDict,
    enc: &StateDict,
    dec: &StateDict,
    opts: &ImportOptions,
) -> Result<ModelConfig, ImportError> {
    let e = "encoder_state_dict";
    let out = |d: &StateDict, key: &str, name: &str| shape_of(file, d, key, name).map(|s| s[0]);
    let mut fi = Vec::with_capacity(5);
    let mut fd = Vec::with_capacity(5);
    for l in 1..=4 {
        fi.push(out(enc, e, &format!("calibrated_backprojection{l}.conv_fused.conv.weight"))?);
        fd.push(out(enc, e, &format!("calibrated_backprojection{l}.conv_depth.conv_block.0.conv.weight"))?);
    }
    fi.push(out(enc, e, "conv5_image.conv_block.0.conv.weight")?);
    fd.push(out(enc, e, "conv5_depth.conv_block.0.conv.weight")?);
    let front_end_channels = shape_of(file, enc, e, "conv0_depth.conv.weight")?[1];
    let decoder_filters =
        (0..5).rev().map(|i| out(dec, "decoder_state_dict", &format!("deconv{i}.conv.conv.weight"))).collect::<Result<Vec<_>, _>>()?;
    let variant = match from {
        AuthorsModel::StructMdc => Variant::PLMR,
        AuthorsModel::Kbnet => Variant::P,
    };
    let mut cfg = ModelConfig {
        encoder_image_filters: fi,
        encoder_depth_filters: fd,
        decoder_filters,
        front_end_channels,
        d_min: opts.d_min,
        d_max: opts.d_max,
        intrinsics_scaling: IntrinsicsScaling::HalfResolution,
        ..ModelConfig::for_variant(variant)
    };
    match from {
        AuthorsModel::StructMdc => {
            let key = "mesh_depth_refine_state_dict";
            let s = shape_of(file, front, key, "conv_depth1.conv.weight")?;
            if s[2] != 3 || s[3] != 3 {
                return Err(
                    file.layout(format!("{key}: MDR kernel {}x{} (n_convolution_mesh_depth_refine); only 3 is supported", s[2], s[3]))
                );
            }
            if s[0] != front_end_channels {
                return Err(file.layout(format!("{key}: MDR gives {} channels, the encoder takes {front_end_channels}", s[0])));
            }
        }
        AuthorsModel::Kbnet => {
            let key = "sparse_to_dense_pool_state_dict";
            let n_pool_convs = (0..).take_while(|i| front.contains_key(&format!("pool_convs.{i}.conv.weight"))).count();
            if n_pool_convs == 0 {
                return Err(file.layout(format!("{key}: no pool_convs.0.conv.weight")));
            }
            let pyramid = shape_of(file, front, key, "pool_convs.0.conv.weight")?[1];
            let asked = (opts.min_pool_sizes.len() + opts.max_pool_sizes.len()) as i64;
            if pyramid != asked {
                return Err(file.layout(format!(
                    "{key}: the pool pyramid has {pyramid} kernels, but --min-pool {:?} and --max-pool {:?} give {asked}",
                    opts.min_pool_sizes, opts.max_pool_sizes
                )));
            }
            cfg.min_pool_sizes = opts.min_pool_sizes.clone();
            cfg.max_pool_sizes = opts.max_pool_sizes.clone();
            cfg.n_pool_convs = n_pool_convs;
            cfg.front_end_channels = shape_of(file, front, key, "conv.conv.weight")?[0];
        }
    }
    cfg.validate()?;
    Ok(cfg)
}

/// An imported depth network, ready to save or run.
pub struct ImportedDepth {
    pub vs: VarStore,
    pub model: DepthCompletionModel,
    pub config: ModelConfig,
    pub report: ImportReport,
}

/// Reads an authors' depth checkpoint into a network of ours (on `device`).
pub fn import_depth(path: &Path, from: AuthorsModel, opts: &ImportOptions, device: Device) -> Result<ImportedDepth, ImportError> {
    if opts.min_pool_sizes.iter().chain(&opts.max_pool_sizes).any(|&k| k < 3 || k % 2 == 0) {
        return Err(ImportError::Options(format!(
            "pool kernels must be odd and >= 3: min {:?} max {:?}",
            opts.min_pool_sizes, opts.max_pool_sizes
        )));
    }
    let file = AuthorsFile::read(path)?;
    let mdr_key = ["mesh_depth_refine_state_dict", "refine_mesh_depth_state_dict"].into_iter().find(|k| file.has(k));
    let pool_key = "sparse_to_dense_pool_state_dict";
    let front_key = match (from, mdr_key, file.has(pool_key)) {
        (AuthorsModel::StructMdc, Some(k), _) => k,
        (AuthorsModel::Kbnet, None, true) => pool_key,
        (AuthorsModel::Kbnet, Some(k), _) => {
            return Err(file.layout(format!("this is a Struct-MDC depth checkpoint (it holds {k}), not KBNet's: use --from struct-mdc")))
        }
        (AuthorsModel::StructMdc, None, true) => {
            return Err(file.layout(format!("this is a KBNet depth checkpoint (it holds {pool_key}), not Struct-MDC's: use --from kbnet")))
        }
        (_, None, false) if file.has("encoder_state_dict") && !file.has("decoder_state_dict") => {
            return Err(file.layout("no decoder_state_dict".into()))
        }
        (_, None, false) => {
            return Err(file.layout(format!(
                "not a {} depth checkpoint: no {} (entries: {}); a pose checkpoint goes to --pose",
                from.name(),
                if from == AuthorsModel::Kbnet { pool_key } else { "mesh_depth_refine_state_dict" },
                file.keys().join(", ")
            )))
        }
    };
    let front = file.state_dict(front_key)?;
    let enc = file.state_dict("encoder_state_dict")?;
    let dec = file.state_dict("decoder_state_dict")?;
    let config = infer_depth_config(&file, from, &front, &enc, &dec, opts)?;
    let front_kind = if from == AuthorsModel::StructMdc { "mdr" } else { "pool" };
    let (mapped, skipped) = map_depth_tensors(
        &file,
        &[(front_kind, front_key, &front), ("encoder", "encoder_state_dict", &enc), ("decoder", "decoder_state_dict", &dec)],
    )?;
    let vs = VarStore::new(device);
    let model = DepthCompletionModel::try_new(&vs.root(), &config)?;
    copy_into(&vs, path, &format!("{} network inferred from it", config.variant), &mapped)?;
    let ignored_entries = file
        .keys()
        .into_iter()
        .filter(|k| *k != "train_step" && *k != front_key && *k != "encoder_state_dict" && *k != "decoder_state_dict")
        .map(String::from)
        .collect();
    let report = ImportReport {
        file: path.to_path_buf(),
        from,
        variant: config.variant,
        config: config.clone(),
        train_step: file.train_step(),
        ignored_entries,
        tensors_loaded: mapped.len(),
        parameters_ours: count_parameters(&vs, true),
        parameters_authors: dict_parameters(&[&front, &enc, &dec]),
        skipped,
        pose: None,
    };
    Ok(ImportedDepth { vs, model, config, report })
}

/// Our pose-net variable name for one of the authors' tensors (`Err(why)`: unused by them).
fn our_pose_name(dict: &str, name: &str, ours: &BTreeSet<String>, n_decoder: usize) -> Option<Result<String, &'static str>> {
    let (layer, param) = if let Some(l) = name.strip_suffix(".conv.weight") {
        (l, "conv.weight")
    } else {
        let (l, p) = name.rsplit_once(".batch_norm.")?;
        (l, p)
    };
    let bn = |p: &str| if p == "conv.weight" { "conv.weight".to_string() } else { format!("bn.{p}") };
    let mapped = match dict {
        "encoder" => {
            if layer == "conv1" {
                format!("stem.{}", bn(param))
            } else {
                let rest = layer.strip_prefix("blocks")?;
                let (stage, rest) = rest.split_once('.')?;
                let stage = stage.parse::<usize>().ok()?.checked_sub(2)?;
                let (block, conv) = rest.split_once('.')?;
                let block: usize = block.parse().ok()?;
                let base = format!("stage{stage}.block{block}");
                match conv {
                    "conv1" | "conv2" => format!("{base}.{conv}.{}", bn(param)),
                    "projection" if param == "conv.weight" => {
                        let n = format!("{base}.projection.weight");
                        if !ours.contains(&n) {
                            return Some(Err("projection of a block whose shape does not change: never applied"));
                        }
                        n
                    }
                    _ => return None,
                }
            }
        }
        "decoder" => {
            let i: usize = layer.strip_prefix("conv.")?.parse().ok()?;
            if i == n_decoder {
                if param != "conv.weight" {
                    return None;
                }
                "output.weight".to_string()
            } else {
                format!("decoder{i}.{}", bn(param))
            }
        }
        _ => return None,
    };
    Some(Ok(mapped))
}

/// An imported pose network.
pub struct ImportedPose {
    pub vs: VarStore,
    pub net: PoseNet,
    pub config: PoseNetConfig,
    pub report: PoseImportReport,
}

/// Reads an authors' pose checkpoint (`posenet_model.py`, `resnet18` encoder) into our [`PoseNet`].
pub fn import_pose(path: &Path, device: Device) -> Result<ImportedPose, ImportError> {
    let file = AuthorsFile::read(path)?;
    for k in ["mesh_depth_refine_state_dict", "refine_mesh_depth_state_dict", "sparse_to_dense_pool_state_dict"] {
        if file.has(k) {
            return Err(file.layout(format!("this is a depth checkpoint (it holds {k}), not a pose checkpoint: give it to --depth")));
        }
    }
    let enc = file.state_dict("encoder_state_dict")?;
    let dec = file.state_dict("decoder_state_dict")?;
    // Widths and depth from the shapes: stem, then blocksN.M.conv2 per stage.
    let e = "encoder_state_dict";
    let stem = shape_of(&file, &enc, e, "conv1.conv.weight")?;
    if stem[1] != 6 {
        return Err(file.layout(format!("{e}: the first convolution takes {} channels; the pose net takes 6 (two images)", stem[1])));
    }
    let mut encoder_filters = vec![stem[0]];
    let mut blocks = Vec::new();
    for stage in 2.. {
        let n = (0..).take_while(|b| enc.contains_key(&format!("blocks{stage}.{b}.conv1.conv.weight"))).count();
        if n == 0 {
            break;
        }
        blocks.push(n);
        encoder_filters.push(shape_of(&file, &enc, e, &format!("blocks{stage}.0.conv1.conv.weight"))?[0]);
    }
    let n_decoder = (0..).take_while(|i| dec.contains_key(&format!("conv.{i}.conv.weight"))).count().saturating_sub(1);
    let decoder_filters = (0..n_decoder)
        .map(|i| shape_of(&file, &dec, "decoder_state_dict", &format!("conv.{i}.conv.weight")).map(|s| s[0]))
        .collect::<Result<Vec<_>, _>>()?;
    let config = PoseNetConfig { encoder_filters, blocks, decoder_filters, ..PoseNetConfig::default() };
    config.validate()?;
    let vs = VarStore::new(device);
    let net = PoseNet::new(&vs.root(), &config);
    let ours: BTreeSet<String> = vs.variables().into_keys().collect();
    let mut mapped = Vec::new();
    let mut skipped = Vec::new();
    let mut unexpected = Vec::new();
    for (key, kind, dict) in [(e, "encoder", &enc), ("decoder_state_dict", "decoder", &dec)] {
        for (name, t) in dict.iter() {
            match our_pose_name(kind, name, &ours, n_decoder) {
                Some(Ok(n)) => mapped.push((n, format!("{key}.{name}"), t)),
                Some(Err(why)) => skipped.push(Skipped { name: format!("{key}.{name}"), parameters: numel(&t.shape), why }),
                None => unexpected.push(format!("{key}.{name}")),
            }
        }
    }
    if !unexpected.is_empty() {
        return Err(ImportError::Mismatch {
            path: path.to_path_buf(),
            what: "authors' pose network".into(),
            problems: format!("{} unexpected tensor(s): {}", unexpected.len(), unexpected.join(", ")),
        });
    }
    copy_into(&vs, path, "pose network inferred from it", &mapped)?;
    let report = PoseImportReport {
        file: path.to_path_buf(),
        config: config.clone(),
        train_step: file.train_step(),
        tensors_loaded: mapped.len(),
        parameters_ours: count_parameters(&vs, true),
        parameters_authors: dict_parameters(&[&enc, &dec]),
        skipped,
    };
    Ok(ImportedPose { vs, net, config, report })
}

/// Parameters the authors' code builds for a configuration of ours: ours plus the weights their
/// forward never reads (KBNet's level-3 image convolution). For `bench models`.
pub fn authors_parameter_count(cfg: &ModelConfig, ours: i64) -> i64 {
    let fi = &cfg.encoder_image_filters;
    ours + fi[2] * fi[3] * 9
}

/// Parameters of the authors' pose network for a configuration of ours: ours plus a 1x1
/// projection in every residual block that has none here.
pub fn authors_pose_parameter_count(cfg: &PoseNetConfig, ours: i64) -> i64 {
    let f = &cfg.encoder_filters;
    let mut extra = 0;
    for (s, &n) in cfg.blocks.iter().enumerate() {
        for b in 0..n {
            let (c_in, stride) = if b == 0 { (f[s], if s == 0 { 1 } else { 2 }) } else { (f[s + 1], 1) };
            if c_in == f[s + 1] && stride == 1 {
                extra += c_in * f[s + 1];
            }
        }
    }
    ours + extra
}

/// The file of the pose network in an imported (or training) checkpoint folder.
pub const POSE_NET_FILE: &str = "pose_net.safetensors";
/// The pose network's configuration beside it.
pub const POSE_NET_CONFIG_FILE: &str = "pose_net.json";
/// The import report (JSON) in an imported checkpoint folder.
pub const IMPORT_REPORT_FILE: &str = "import.json";

/// Writes an import to the folder `out` (which must not exist, or be empty): `model.safetensors`
/// and `config.json` (a checkpoint like any other), `pose_net.safetensors` and `pose_net.json` when
/// a pose network was imported, and `import.json`. Everything goes to a hidden sibling folder
/// first, renamed to `out` at the end, so a failed import leaves nothing at `out`.
pub fn save_import(out: &Path, depth: &ImportedDepth, pose: Option<&ImportedPose>) -> Result<(), ImportError> {
    let io = |path: &Path, e: std::io::Error| ImportError::Model(crate::error::ModelError::Io { path: path.to_path_buf(), source: e });
    if out.exists() {
        let empty = out.is_dir() && std::fs::read_dir(out).map_err(|e| io(out, e))?.next().is_none();
        if !empty {
            return Err(ImportError::Options(format!("{} exists and is not an empty folder: nothing was written", out.display())));
        }
    }
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "import".into());
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| io(parent, e))?;
    let partial = parent.join(format!(".{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&partial);
    let result = (|| -> Result<(), ImportError> {
        std::fs::create_dir_all(&partial).map_err(|e| io(&partial, e))?;
        crate::checkpoint::save_checkpoint(&partial, &depth.vs, &depth.config)?;
        let mut report = depth.report.clone();
        if let Some(p) = pose {
            crate::checkpoint::save_var_store(&partial.join(POSE_NET_FILE), &p.vs)?;
            let json = serde_json::to_string_pretty(&p.config).expect("a pose config serialises");
            let path = partial.join(POSE_NET_CONFIG_FILE);
            std::fs::write(&path, json + "\n").map_err(|e| io(&path, e))?;
            report.pose = Some(p.report.clone());
        }
        let json = serde_json::to_string_pretty(&report).expect("a report serialises");
        let path = partial.join(IMPORT_REPORT_FILE);
        std::fs::write(&path, json + "\n").map_err(|e| io(&path, e))?;
        if out.exists() {
            std::fs::remove_dir(out).map_err(|e| io(out, e))?;
        }
        std::fs::rename(&partial, out).map_err(|e| io(out, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&partial);
    }
    result
}
