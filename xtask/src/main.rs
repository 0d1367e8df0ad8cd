//! # xtask
//!
//! structmdc's project automation, in the style of rust-analyzer's xtask: `cargo xtask <command>`.
//! It stays thin: it parses commands and calls library crates. It never depends on tch, so it builds
//! before libtorch exists; commands that need libtorch run the `structmdc` binary after `setup`.

mod data;
mod demo;
mod setup;
mod test;
mod torch;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "structmdc project automation", version)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Fetch libtorch 2.11.0 (CPU) from PyPI wheels into target/libtorch (sha256-checked; idempotent).
    Setup,
    /// Run setup, then every test of the workspace (tch crates and doctests included).
    Test {
        /// Extra arguments passed to `cargo test` (e.g. `-- --nocapture`).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Render procedural indoor RGB-D sequences in VOID's exact on-disk layout (with ground-truth lines).
    SynthVoid(data::SynthVoidArgs),
    /// The structural sketch of one frame: CDT mesh of its point and line features, rasterised to mesh depth.
    Sketch(data::SketchArgs),
    /// Prepare VOID (or synth-void output): detect features, sample depth, sketch, write triplet lists and a manifest.
    PrepareVoid(data::PrepareVoidArgs),
    /// Prepare NYUv2 (the sparse-to-dense HDF5 release; needs the `hdf5` feature and libhdf5).
    PrepareNyu(data::PrepareDirArgs),
    /// Prepare PLAD (the authors' release: its SLAM sparse depth and mesh_uv triangles).
    PreparePlad(data::PrepareDirArgs),
    /// Train one variant (`structmdc train`): --config FILE [--variant P|P+L|P+L+M|P+L+M+R] [--data DIR] [--out DIR]
    /// [--steps N] [--device cpu|cuda] [--resume].
    #[command(disable_help_flag = true)]
    Train {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Import the authors' released PyTorch checkpoints (`structmdc import`): --from struct-mdc|kbnet --depth FILE.pth
    /// [--pose FILE.pth] --out DIR [--dataset void|nyu|plad].
    #[command(disable_help_flag = true)]
    Import {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Evaluate checkpoints and the classical rows (`structmdc eval`): --data DIR [--split test] --checkpoints DIR...
    /// [--table] [--format md|latex] [--out DIR].
    #[command(disable_help_flag = true)]
    Eval {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Benchmarks: `bench models` (forward latency of KBNet vs Struct-MDC, parameter counts), `bench sketch`
    /// (criterion: structural sketch vs a locate-every-pixel rasteriser).
    Bench {
        #[command(subcommand)]
        what: Bench,
    },
    /// The quick start: synthetic data -> preparation -> training of Struct-MDC and KBNet -> evaluation tables and figures.
    Demo(demo::DemoArgs),
}

#[derive(Subcommand)]
enum Bench {
    /// `structmdc bench-models` (flags: --height --width --iters --threads --device --json).
    #[command(disable_help_flag = true)]
    Models {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// `cargo bench -p structmdc-raster --bench sketch`.
    Sketch,
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Cmd::Setup => setup::run().map(|_| ()),
        Cmd::Test { args } => test::run(&args),
        Cmd::SynthVoid(a) => data::synth_void(a),
        Cmd::Sketch(a) => data::sketch(a),
        Cmd::PrepareVoid(a) => data::prepare_void(a),
        Cmd::PrepareNyu(a) => data::prepare_nyu(a),
        Cmd::PreparePlad(a) => data::prepare_plad(a),
        Cmd::Train { args } => torch::structmdc(std::iter::once("train".to_string()).chain(args)),
        Cmd::Eval { args } => torch::structmdc(std::iter::once("eval".to_string()).chain(args)),
        Cmd::Import { args } => torch::structmdc(std::iter::once("import".to_string()).chain(args)),
        Cmd::Bench { what: Bench::Models { args } } => torch::structmdc(std::iter::once("bench-models".to_string()).chain(args)),
        Cmd::Bench { what: Bench::Sketch } => bench_sketch(),
        Cmd::Demo(a) => demo::run(a),
    }
}

fn bench_sketch() -> Result<()> {
    let status = std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["bench", "-p", "structmdc-raster", "--bench", "sketch"])
        .current_dir(setup::project_root())
        .status()?;
    anyhow::ensure!(status.success(), "cargo bench failed ({status})");
    Ok(())
}
