//! Commands that need libtorch: xtask never links tch, so these provision libtorch (`setup`) and
//! then run the `structmdc` binary of `crates/cli` through cargo, forwarding the flags.

use anyhow::{bail, Context, Result};
use std::ffi::OsStr;
use std::process::{Command, ExitStatus};

use crate::setup;

/// Whether libhdf5 (with its headers) can be linked: `pkg-config hdf5`. Then the NYUv2 HDF5
/// reader is built in (`prepare-nyu`), and `cargo xtask test` compiles and tests it.
pub fn hdf5_available() -> bool {
    Command::new("pkg-config").args(["--exists", "hdf5"]).status().is_ok_and(|s| s.success())
}

/// `cargo run -p structmdc-cli --bin structmdc -- <args>` in the workspace root, after setup (with
/// the `hdf5` feature where libhdf5 is installed); an error if it fails.
pub fn structmdc<I, S>(args: I) -> Result<()>
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let status = structmdc_status(args)?;
    if !status.success() {
        bail!("structmdc exited with {status}");
    }
    Ok(())
}

/// [`structmdc`], returning how the process ended (the binary has printed its own error).
pub fn structmdc_status<I, S>(args: I) -> Result<ExitStatus>
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let lt = setup::run()?;
    let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    if !lt.managed {
        // A user libtorch lies outside target/, where the committed $ORIGIN rpath points.
        cmd.arg("--config").arg(format!("build.rustflags=[\"-C\", \"link-arg=-Wl,-rpath,{}\"]", lt.dir.join("lib").display()));
    }
    cmd.args(["run", "--quiet", "-p", "structmdc-cli", "--bin", "structmdc"]);
    if hdf5_available() {
        cmd.args(["--features", "hdf5"]);
    }
    cmd.arg("--").args(args);
    cmd.current_dir(setup::project_root());
    cmd.status().context("running cargo")
}
