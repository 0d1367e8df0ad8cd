//! # xtask
//!
//! structmdc's project automation, in the style of rust-analyzer's xtask: `cargo xtask <command>`.
//! It keeps only what is about the project, not the method: `setup` (libtorch), `test` (the tidy
//! gate and the whole suite), `demo` (the quick start), `ablation` (the paper's ablation at CPU
//! scale, orchestrating the binary's commands) and `bench sketch` (criterion). Every other
//! command is the `structmdc` binary's (crates/cli): xtask provisions libtorch and forwards the
//! command line to it unchanged, so the flags are declared once. It never depends on tch or on the
//! project's library crates, so it builds in seconds before libtorch exists.

mod ablation;
mod demo;
mod setup;
mod test;
mod torch;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// The `structmdc` commands xtask forwards (their flags: `cargo xtask <command> --help`).
const FORWARDED: &str =
    "complete, import, sketch, synth-void, prepare-void, prepare-nyu, prepare-plad, train, eval, diagnose, bench models";

#[derive(Parser)]
#[command(
    name = "cargo xtask",
    bin_name = "cargo xtask",
    about = "structmdc project automation",
    version,
    after_help = format!("Every other command is the structmdc binary's, forwarded unchanged after setup:\n  {FORWARDED}\n`cargo xtask <command> --help` shows its flags.")
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Fetch libtorch 2.11.0 (CPU) from PyPI wheels into target/libtorch (sha256-checked; idempotent).
    Setup,
    /// Setup, the tidy gate (fmt, clippy, docs), then every test of the workspace (tch crates and doctests included).
    Test {
        /// Skip the tidy gate (fmt, clippy, docs): the tests alone.
        #[arg(long)]
        no_tidy: bool,
        /// Extra arguments passed to `cargo test` (e.g. `-- --nocapture`).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// The quick start: synthetic data -> preparation -> training of Struct-MDC and KBNet -> evaluation tables and figures.
    Demo(demo::DemoArgs),
    /// The paper's ablation at CPU scale: synthetic benchmark -> preparation -> P, P+L, P+L+M, P+L+M+R (and a
    /// supervised bound) over seeds -> diagnostics -> evaluation -> the table with spreads.
    Ablation(ablation::AblationArgs),
    /// `bench sketch`: criterion, structural sketch vs a locate-every-pixel rasteriser; `bench models ...`: the
    /// structmdc binary's network benchmark.
    #[command(disable_help_flag = true)]
    Bench {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// A structmdc command (see below).
    #[command(external_subcommand)]
    Structmdc(Vec<String>),
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Cmd::Setup => setup::run().map(|_| ()),
        Cmd::Test { no_tidy, args } => test::run(&args, !no_tidy),
        Cmd::Demo(a) => demo::run(a),
        Cmd::Ablation(a) => ablation::run(a),
        Cmd::Bench { args } if args.first().map(String::as_str) == Some("sketch") => bench_sketch(&args[1..]),
        Cmd::Bench { args } => torch::structmdc(std::iter::once("bench".to_string()).chain(args)),
        Cmd::Structmdc(args) => torch::structmdc(args),
    }
}

fn bench_sketch(extra: &[String]) -> Result<()> {
    let status = std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["bench", "-p", "structmdc-raster", "--bench", "sketch"])
        .args(extra)
        .current_dir(setup::project_root())
        .status()?;
    anyhow::ensure!(status.success(), "cargo bench failed ({status})");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn structmdc_commands_are_forwarded_with_their_flags_untouched() {
        let argv = ["cargo xtask", "prepare-void", "--root", "r", "--out", "o", "--limit", "3", "--whatever", "x"];
        match Cli::try_parse_from(argv).unwrap().command {
            Cmd::Structmdc(args) => assert_eq!(args, ["prepare-void", "--root", "r", "--out", "o", "--limit", "3", "--whatever", "x"]),
            _ => panic!("not forwarded"),
        }
        match Cli::try_parse_from(["cargo xtask", "bench", "models", "--warmup", "1"]).unwrap().command {
            Cmd::Bench { args } => assert_eq!(args, ["models", "--warmup", "1"]),
            _ => panic!("not bench"),
        }
    }
}
