//! # xtask
//!
//! structmdc's project automation, in the style of rust-analyzer's xtask: `cargo xtask <command>`.
//! It stays thin: it parses commands and calls library crates. It never depends on tch, so it builds
//! before libtorch exists; commands that need libtorch run the `structmdc` binary after `setup`.

mod data;
mod setup;
mod test;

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
    }
}
