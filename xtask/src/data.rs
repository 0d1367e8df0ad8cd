//! Data commands: thin wrappers over the tch-free library crates.

use anyhow::{bail, Context, Result};
use std::path::PathBuf;

/// Parses `WxH` (e.g. `640x480`).
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("expected WxH, e.g. 640x480, got {s:?}"))?;
    let w: u32 = w.trim().parse().map_err(|_| format!("bad width in {s:?}"))?;
    let h: u32 = h.trim().parse().map_err(|_| format!("bad height in {s:?}"))?;
    if w == 0 || h == 0 {
        return Err(format!("size must be positive, got {s:?}"));
    }
    Ok((w, h))
}

#[derive(clap::Args, Debug)]
pub struct SynthVoidArgs {
    /// Output folder; receives void_<density>/ exactly as the VOID release.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 4)]
    pub sequences: usize,
    /// Frames per sequence.
    #[arg(long, default_value_t = 40)]
    pub frames: usize,
    /// Image size WxH; VOID's intrinsics are scaled to it.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub size: (u32, u32),
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sparse VIO-like points per frame (VOID's 150, 500 or 1500).
    #[arg(long, default_value_t = 150)]
    pub density: usize,
    /// Gaussian sensor noise (standard deviation on [0, 1] intensities).
    #[arg(long, default_value_t = 0.01)]
    pub noise: f32,
}

pub fn synth_void(a: SynthVoidArgs) -> Result<()> {
    let cfg = structmdc_synth::SynthConfig {
        out: a.out,
        sequences: a.sequences,
        frames: a.frames,
        width: a.size.0,
        height: a.size.1,
        seed: a.seed,
        density: a.density,
        noise: a.noise,
    };
    eprintln!(
        "synth-void: rendering {} sequences x {} frames at {}x{} into {}",
        cfg.sequences,
        cfg.frames,
        cfg.width,
        cfg.height,
        cfg.out.display()
    );
    let report = structmdc_synth::generate(&cfg).context("synth-void")?;
    eprintln!(
        "synth-void: wrote {} frames to {} ({:.1} frames/s); {:.0} points and {:.0} visible GT lines a frame; {:.1}% of depths in 0.2-5 m",
        report.frames_written,
        report.density_dir.display(),
        report.frames_per_second,
        report.mean_points_per_frame,
        report.mean_lines_per_frame,
        100.0 * report.fraction_depth_in_range
    );
    if report.frames_written == 0 {
        bail!("synth-void wrote no frames");
    }
    Ok(())
}
