//! `structmdc import`: the authors' released PyTorch checkpoints as checkpoints of ours.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use structmdc_models::{import_depth, import_pose, save_import, AuthorsModel, ImportOptions};
use tch::Device;

/// Whose code wrote the checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum From {
    /// url-kaist/Struct-MDC's depth_model-*.pth (MDR + KBNet encoder/decoder): our P+L+M+R.
    StructMdc,
    /// alexklwong/calibrated-backprojection-network's kbnet-*.pth: our P.
    Kbnet,
}

/// The data set whose run scripts give the depth range (and KBNet's pool sizes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Dataset {
    Void,
    Nyu,
    Plad,
}

#[derive(clap::Args)]
pub struct ImportArgs {
    /// Whose code wrote --depth.
    #[arg(long, value_enum)]
    from: From,
    /// The depth checkpoint (.pth, zip or pre-1.6 format).
    #[arg(long)]
    depth: PathBuf,
    /// The pose checkpoint (pose_model-*.pth), for fine-tuning with `train --init`.
    #[arg(long)]
    pose: Option<PathBuf>,
    /// Output checkpoint folder (must not exist, or be empty).
    #[arg(long)]
    out: PathBuf,
    /// Depth range and pool sizes from this data set's run scripts.
    #[arg(long, value_enum, default_value = "void")]
    dataset: Dataset,
    /// Override the smallest predicted depth (min_predict_depth), metres.
    #[arg(long)]
    min_depth: Option<f64>,
    /// Override the largest predicted depth (max_predict_depth), metres.
    #[arg(long)]
    max_depth: Option<f64>,
    /// KBNet min-pool kernel sizes (they have no weights, so the file cannot tell), e.g. 15,17.
    #[arg(long, value_delimiter = ',')]
    min_pool_sizes: Option<Vec<i64>>,
    /// KBNet max-pool kernel sizes, e.g. 23,27,29.
    #[arg(long, value_delimiter = ',')]
    max_pool_sizes: Option<Vec<i64>>,
}

pub fn run(a: ImportArgs) -> Result<()> {
    let dataset = match a.dataset {
        Dataset::Void => "void",
        Dataset::Nyu => "nyu",
        Dataset::Plad => "plad",
    };
    let mut opts = ImportOptions::for_dataset(dataset)?;
    if let Some(d) = a.min_depth {
        opts.d_min = d;
    }
    if let Some(d) = a.max_depth {
        opts.d_max = d;
    }
    if let Some(p) = a.min_pool_sizes {
        opts.min_pool_sizes = p;
    }
    if let Some(p) = a.max_pool_sizes {
        opts.max_pool_sizes = p;
    }
    for input in std::iter::once(&a.depth).chain(a.pose.as_ref()) {
        if !input.is_file() {
            bail!("{}: no such file", input.display());
        }
    }
    if a.out.exists() && !(a.out.is_dir() && std::fs::read_dir(&a.out)?.next().is_none()) {
        bail!("{}: exists and is not an empty folder; nothing was written", a.out.display());
    }
    let from = match a.from {
        From::StructMdc => AuthorsModel::StructMdc,
        From::Kbnet => AuthorsModel::Kbnet,
    };
    let depth = import_depth(&a.depth, from, &opts, Device::Cpu).context("import")?;
    let pose = a.pose.as_ref().map(|p| import_pose(p, Device::Cpu)).transpose().context("import")?;
    let mut report = depth.report.clone();
    report.pose = pose.as_ref().map(|p| p.report.clone());
    print!("{report}");
    save_import(&a.out, &depth, pose.as_ref()).context("import")?;
    println!(
        "wrote {} (config.json, model.safetensors{}, import.json)",
        a.out.display(),
        if pose.is_some() { ", pose_net.safetensors" } else { "" }
    );
    Ok(())
}
