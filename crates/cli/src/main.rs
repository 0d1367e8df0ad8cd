//! # structmdc
//!
//! The command-line front end of structmdc. Each subcommand parses flags and calls a library
//! crate: `train` (structmdc-train), `eval` (structmdc-eval), `complete` (inference on your own
//! frames, structmdc-eval's prediction path), `sketch` (structmdc-raster), `bench-models`
//! (structmdc-models). `cargo xtask train|eval|bench models|demo` run this binary after
//! provisioning libtorch.

mod bench;
mod complete;
mod import;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "structmdc", about = "Struct-MDC depth completion from point and line features", version)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Dense depth for your own frame(s): image + point/line features + K + a checkpoint.
    Complete(complete::CompleteArgs),
    /// The authors' released PyTorch checkpoints (Struct-MDC or KBNet, with the pose net) as a checkpoint of ours.
    Import(import::ImportArgs),
    /// The structural sketch alone: CDT mesh of the features, rasterised to mesh depth.
    Sketch(SketchArgs),
    /// Unsupervised training of one variant (P, P+L, P+L+M, P+L+M+R) with the pose network.
    Train(TrainArgs),
    /// Evaluate checkpoints and the classical rows on a prepared split; print the paper's tables.
    Eval(EvalArgs),
    /// Forward latency of KBNet (P) and Struct-MDC (P+L+M+R) in one run, with the structural sketch's cost.
    BenchModels(bench::BenchModelsArgs),
}

fn parse_kebab<T: serde::de::DeserializeOwned>(s: &str) -> Result<T, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string())).map_err(|e| format!("{s:?}: {e}"))
}

#[derive(clap::Args)]
struct SketchArgs {
    #[arg(long)]
    image: PathBuf,
    #[arg(long)]
    features: PathBuf,
    #[arg(long)]
    intrinsics: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    /// plane (inverse depth barycentric, exact for planar facets) or image-linear.
    #[arg(long, default_value = "plane", value_parser = parse_kebab::<structmdc_raster::FillMode>)]
    mode: structmdc_raster::FillMode,
    /// Plain Delaunay of the points alone.
    #[arg(long)]
    points_only: bool,
}

#[derive(clap::Args)]
struct TrainArgs {
    /// Training configuration (configs/*.json).
    #[arg(long)]
    config: PathBuf,
    /// The ablation variant (overrides the configuration).
    #[arg(long, value_enum)]
    variant: Option<VariantArg>,
    /// Prepared data folder (overrides the configuration).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Output folder for checkpoints, logs and the loss curve.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Number of optimisation steps (overrides the configuration's steps or epochs).
    #[arg(long)]
    steps: Option<u64>,
    /// cpu or cuda.
    #[arg(long)]
    device: Option<String>,
    /// Continue from OUT/checkpoints/latest, with the optimiser state.
    #[arg(long)]
    resume: bool,
    /// Start from these weights (a checkpoint folder: `structmdc import`'s output, or a training step folder);
    /// its pose_net.safetensors, when present, starts the pose network. The network's widths come from it.
    #[arg(long, conflicts_with = "resume")]
    init: Option<PathBuf>,
    /// Start afresh in an --out folder that holds another run (its checkpoints and logs are removed).
    #[arg(long, conflicts_with = "resume")]
    force: bool,
}

/// The ablation variants as a command-line choice (`--help` lists them; a bad value is a usage error).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum VariantArg {
    /// KBNet: sparse depth of the points.
    #[value(name = "P")]
    P,
    /// Sparse depth of points and line pixels.
    #[value(name = "P+L")]
    PL,
    /// Mesh depth through the sparse-to-dense pool.
    #[value(name = "P+L+M")]
    PLM,
    /// Struct-MDC: mesh depth refined by MDR.
    #[value(name = "P+L+M+R")]
    PLMR,
}

impl From<VariantArg> for structmdc_models::Variant {
    fn from(v: VariantArg) -> Self {
        use structmdc_models::Variant;
        match v {
            VariantArg::P => Variant::P,
            VariantArg::PL => Variant::PL,
            VariantArg::PLM => Variant::PLM,
            VariantArg::PLMR => Variant::PLMR,
        }
    }
}


#[derive(clap::Args)]
struct EvalArgs {
    /// Prepared data folder (cargo xtask prepare-*).
    #[arg(long)]
    data: PathBuf,
    /// test (test_frames.txt) or train.
    #[arg(long, default_value = "test")]
    split: String,
    /// Checkpoint folders (each with config.json naming its variant).
    #[arg(long, num_args = 1..)]
    checkpoints: Vec<PathBuf>,
    /// Print the results table (and the ablation table when P..P+L+M+R are all given).
    #[arg(long)]
    table: bool,
    /// md or latex.
    #[arg(long, default_value = "md")]
    format: String,
    /// Output folder: per-frame metrics, summary, figures.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Only the first N frames of the split.
    #[arg(long)]
    limit: Option<usize>,
    /// Skip the classical (no-network) rows.
    #[arg(long)]
    no_classical: bool,
    /// Number of frames to draw figures for.
    #[arg(long, default_value_t = 2)]
    figures: usize,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Score the centre crop without this many pixels on each side, the networks running on it (the
    /// authors' VOID and NYUv2 protocol: 16, i.e. 608x448 of 640x480; 0 for PLAD).
    #[arg(long, default_value_t = 16)]
    crop_margin: u32,
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Cmd::Complete(a) => complete::run(a),
        Cmd::Import(a) => import::run(a),
        Cmd::Sketch(a) => {
            let mut job = structmdc_raster::SketchJob::new(&a.image, &a.features, &a.out);
            job.intrinsics = a.intrinsics;
            job.mode = a.mode;
            job.points_only = a.points_only;
            let r = structmdc_raster::run_sketch(&job).context("sketch")?;
            let cfg = job.mesh;
            eprintln!(
                "sketch: {} triangles, {} pixels covered, mesh {:.2} ms + raster {:.2} ms",
                r.stats.triangles, r.covered_pixels, r.mesh_ms, r.raster_ms
            );
            let (pc, lc) = (r.stats.points_dropped.over_cap, r.stats.lines_dropped.over_cap);
            if pc + lc > 0 {
                eprintln!(
                    "sketch: the per-frame cap applied: {pc} point(s) beyond max_points {} and {lc} line(s) beyond max_lines {} were left out",
                    cfg.max_points, cfg.max_lines
                );
            }
            for f in &r.outputs {
                eprintln!("  wrote {}", f.display());
            }
            Ok(())
        }
        Cmd::Train(a) => {
            let cfg = structmdc_train::TrainConfig::from_file(&a.config)?;
            let overrides = structmdc_train::TrainOverrides {
                variant: a.variant.map(Into::into),
                init: a.init,
                force: a.force,
                data: a.data,
                out: a.out,
                steps: a.steps,
                device: a.device,
                resume: a.resume,
            };
            let report = structmdc_train::run_training(&cfg, &overrides).context("train")?;
            eprintln!(
                "train: {} steps {}..{} in {:.1} s ({:.2} steps/s); last checkpoint {}",
                report.variant,
                report.start_step,
                report.final_step,
                report.seconds,
                report.steps_per_second,
                report.final_checkpoint.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "none".into())
            );
            if report.final_step > report.start_step {
                eprintln!("train: {}", report.mean_times.breakdown());
            }
            if let Some(v) = report.validations.last() {
                eprintln!("train: last validation {}", serde_json::to_string(v)?);
            }
            eprintln!("train: logs and loss curve in {}", report.out.display());
            Ok(())
        }
        Cmd::Eval(a) => eval(a),
        Cmd::BenchModels(a) => bench::run(a),
    }
}

fn eval(a: EvalArgs) -> Result<()> {
    use structmdc_eval::{render_ablation_table, render_table, run_eval, EvalConfig, FigureSelect, TableFormat};
    let format: TableFormat = a.format.parse()?;
    // Figures are pictures on disk: without --out only the table was asked for.
    let figures = if a.figures > 0 && a.out.is_some() { vec![FigureSelect::Count(a.figures)] } else { Vec::new() };
    let cfg = EvalConfig {
        data: a.data,
        split: a.split.parse()?,
        checkpoints: a.checkpoints,
        classical: !a.no_classical,
        limit: a.limit,
        device: a.device,
        out: a.out,
        figures,
        crop_margin: a.crop_margin,
        ..Default::default()
    };
    eprintln!(
        "eval: {} checkpoint(s){} on the {} split of {}",
        cfg.checkpoints.len(),
        if cfg.classical { " and the classical rows" } else { "" },
        cfg.split,
        cfg.data.display()
    );
    let report = run_eval(&cfg).context("eval")?;
    if a.table {
        println!("{}", render_table(&report, format));
        if let Some(ablation) = render_ablation_table(&report, format) {
            println!();
            println!("{ablation}");
        }
    } else {
        for m in &report.methods {
            let e = m.metrics.mean.as_ref();
            println!(
                "{}: MAE {} mm, RMSE {} mm over {} frames ({:.1} ms/frame)",
                m.name,
                e.map(|e| format!("{:.1}", e.mae_mm)).unwrap_or_else(|| "-".into()),
                e.map(|e| format!("{:.1}", e.rmse_mm)).unwrap_or_else(|| "-".into()),
                m.metrics.images,
                m.ms_per_frame
            );
        }
    }
    for f in &report.figures {
        eprintln!("eval: figure {}", f.grid.display());
    }
    if let Some(out) = &cfg.out {
        eprintln!("eval: per-frame metrics, summary, tables and figures in {}", out.display());
    }
    Ok(())
}
