//! Commands that need libtorch: xtask never links tch, so these provision libtorch (`setup`) and
//! then run the `structmdc` binary of `crates/cli` through cargo, forwarding the flags.

use anyhow::{bail, Context, Result};
use std::ffi::OsStr;
use std::process::Command;

use crate::setup;

/// `cargo run -p structmdc-cli --bin structmdc -- <args>` in the workspace root, after setup.
pub fn structmdc<I, S>(args: I) -> Result<()>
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
    cmd.args(["run", "--quiet", "-p", "structmdc-cli", "--bin", "structmdc", "--"]).args(args);
    cmd.current_dir(setup::project_root());
    let status = cmd.status().context("running cargo")?;
    if !status.success() {
        bail!("structmdc exited with {status}");
    }
    Ok(())
}
