//! `cargo xtask test`: setup, then the whole workspace's tests (tch crates and doctests included).

use anyhow::{bail, Result};
use std::process::Command;
use std::time::Instant;

use crate::setup;

pub fn run(extra: &[String]) -> Result<()> {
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
    let cargo = |args: &[&str]| {
        let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        for cfg in &config {
            c.arg("--config").arg(cfg);
        }
        c.args(args).args(extra).current_dir(setup::project_root());
        c
    };

    eprintln!("test: building the workspace's tests (first build compiles torch-sys' C++: a few minutes)");
    let t1 = Instant::now();
    if !cargo(&["test", "--workspace", "--no-run"]).status()?.success() {
        bail!("building the tests failed");
    }
    let t_build = t1.elapsed();

    eprintln!("test: running the workspace's tests and doctests");
    let t2 = Instant::now();
    let ok = cargo(&["test", "--workspace"]).status()?.success();
    let t_test = t2.elapsed();
    eprintln!(
        "test: setup {:.1} s, build {:.1} s, tests {:.1} s",
        t_setup.as_secs_f64(),
        t_build.as_secs_f64(),
        t_test.as_secs_f64()
    );
    if !ok {
        bail!("tests failed");
    }
    Ok(())
}
