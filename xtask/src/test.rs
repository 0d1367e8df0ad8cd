//! `cargo xtask test`: setup, the tidy gate (formatting, clippy, docs), then the whole workspace's
//! tests (tch crates and doctests included). The NYUv2 HDF5 reader is compiled and tested whenever
//! the system HDF5 library is there (`.ci/run` installs it), so it cannot rot unseen.

use anyhow::{bail, Context, Result};
use std::process::Command;
use std::time::Instant;

use crate::setup;
use crate::torch::hdf5_available;

/// `cargo fmt` and `cargo clippy` are rustup components: add them when missing.
fn ensure_component(cargo_subcommand: &str, component: &str) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    if Command::new(&cargo).args([cargo_subcommand, "--version"]).output().is_ok_and(|o| o.status.success()) {
        return Ok(());
    }
    eprintln!("test: `cargo {cargo_subcommand}` is missing: rustup component add {component}");
    let ok = Command::new("rustup").args(["component", "add", component]).status().context("running rustup")?.success();
    if !ok {
        bail!("`cargo {cargo_subcommand}` is needed by the tidy gate: `rustup component add {component}` failed");
    }
    Ok(())
}

pub fn run(extra: &[String], tidy: bool) -> Result<()> {
    let t0 = Instant::now();
    let lt = setup::run()?;
    let t_setup = t0.elapsed();

    let lib = lt.dir.join("lib");
    // rustdoc links doctests in a temporary folder, so the $ORIGIN rpath of .cargo/config.toml does not
    // reach them: give them an absolute one, at run time only (never committed).
    let mut config = vec![format!("build.rustdocflags=[\"-C\", \"link-arg=-Wl,-rpath,{}\"]", lib.display())];
    if !lt.managed {
        // A user libtorch is outside target/, where the committed $ORIGIN rpath points.
        config.push(format!("build.rustflags=[\"-C\", \"link-arg=-Wl,-rpath,{}\"]", lib.display()));
    }
    let mut features: Vec<&str> = Vec::new();
    if hdf5_available() {
        features.extend(["--features", "structmdc-prepare/hdf5,structmdc-cli/hdf5"]);
    } else {
        eprintln!("test: WARNING: libhdf5 not found (pkg-config hdf5): the NYUv2 HDF5 reader is not compiled; install libhdf5-dev");
    }
    let cargo = |config: &[String], args: &[&str]| {
        let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        for cfg in config {
            c.arg("--config").arg(cfg);
        }
        c.args(args).current_dir(setup::project_root());
        c
    };
    let mut times = vec![("setup", t_setup.as_secs_f64())];
    let mut step = |name: &'static str, what: &str, mut cmd: Command| -> Result<()> {
        eprintln!("test: {what}");
        let t = Instant::now();
        let ok = cmd.status().with_context(|| format!("running {name}"))?.success();
        times.push((name, t.elapsed().as_secs_f64()));
        if !ok {
            bail!("{name} failed");
        }
        Ok(())
    };

    if tidy {
        ensure_component("fmt", "rustfmt")?;
        ensure_component("clippy", "clippy")?;
        step("fmt", "tidy: formatting (cargo fmt --check; rustfmt.toml)", cargo(&[], &["fmt", "--all", "--check"]))?;
        let mut clippy = cargo(&config, &["clippy", "--workspace", "--all-targets", "--quiet"]);
        clippy.args(&features).args(["--", "-D", "warnings"]);
        step("clippy", "tidy: cargo clippy --workspace --all-targets -- -D warnings", clippy)?;
        // Only rustdoc's own flags here: docs are not linked, so the rpath does not matter.
        let mut doc = cargo(&["build.rustdocflags=[\"-D\", \"warnings\"]".to_string()], &["doc", "--workspace", "--no-deps", "--quiet"]);
        doc.args(&features);
        step("doc", "tidy: cargo doc --workspace --no-deps (warnings are errors)", doc)?;
    }

    let mut build = cargo(&config, &["test", "--workspace", "--no-run"]);
    build.args(&features).args(extra);
    step("build", "building the workspace's tests (first build compiles torch-sys' C++: a few minutes)", build)?;
    let mut test = cargo(&config, &["test", "--workspace"]);
    test.args(&features).args(extra);
    let result = step("tests", "running the workspace's tests and doctests", test);
    let summary: Vec<String> = times.iter().map(|(n, s)| format!("{n} {s:.1} s")).collect();
    eprintln!("test: {}", summary.join(", "));
    result.map_err(|_| anyhow::anyhow!("tests failed"))
}
