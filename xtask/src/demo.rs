//! `cargo xtask demo`: the README's first command. On a fresh clone it provisions libtorch,
//! renders a small synthetic VOID-format data set, prepares it (features, structural sketches,
//! triplets), trains Struct-MDC (P+L+M+R) and the KBNet baseline (P) with a small budget
//! (configs/synth-tiny.json), evaluates both with the classical rows, prints the table and writes
//! the figures. A second run reuses every finished stage.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::{setup, torch};

#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Where everything goes.
    #[arg(long, default_value = "data/demo")]
    pub out: PathBuf,
    /// Training steps per model (default: configs/synth-tiny.json's).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Synthetic sequences (the last one is the test split) and frames per sequence.
    #[arg(long, default_value_t = 4)]
    pub sequences: usize,
    #[arg(long, default_value_t = 30)]
    pub frames: usize,
}

fn stage(n: usize, what: &str) -> Instant {
    eprintln!("\n==> demo [{n}/5] {what}");
    Instant::now()
}

fn done(t: Instant, times: &mut Vec<(String, f64)>, name: &str) {
    let s = t.elapsed().as_secs_f64();
    eprintln!("    ({name}: {s:.1} s)");
    times.push((name.to_string(), s));
}

pub fn run(a: DemoArgs) -> Result<()> {
    let root = setup::project_root();
    let out = if a.out.is_absolute() { a.out.clone() } else { root.join(&a.out) };
    let mut times = Vec::new();

    let t = stage(1, "libtorch 2.11.0 for the networks (cargo xtask setup)");
    setup::run()?;
    done(t, &mut times, "setup");

    let t = stage(2, "rendering a synthetic indoor RGB-D data set in VOID's layout (cargo xtask synth-void)");
    let synth = structmdc_synth::SynthConfig {
        out: out.join("void"),
        sequences: a.sequences,
        frames: a.frames,
        width: 160,
        height: 120,
        seed: 0,
        density: 150,
        noise: 0.01,
    };
    let stamp = out.join("void").join(".demo-synth.json");
    let wanted = serde_json::to_string(&synth)?;
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) {
        eprintln!("    already there: {}", synth.out.display());
    } else {
        // The demo's own data (its stamp changed): regenerating over it is intended.
        let r = structmdc_synth::generate_with(&synth, &structmdc_synth::GenerateOptions { force: true }).context("synth-void")?;
        std::fs::write(&stamp, &wanted)?;
        eprintln!("    wrote {} frames of {} sequences at 160x120 to {}", r.frames_written, r.sequences.len(), r.density_dir.display());
    }
    done(t, &mut times, "synth-void");

    let t = stage(3, "preparing it: detect corners and lines, sample depth, CDT mesh depth, triplets (cargo xtask prepare-void)");
    let prepared = out.join("prepared");
    let cfg = structmdc_prepare::PrepareVoidConfig {
        root: synth.out.clone(),
        density: 150,
        out: prepared.clone(),
        offset: 3,
        ..Default::default()
    };
    let report = structmdc_prepare::prepare_void(&cfg).context("prepare-void")?;
    anyhow::ensure!(report.failed == 0, "prepare-void: {} frame(s) failed; see {}", report.failed, prepared.join("manifest.json").display());
    done(t, &mut times, "prepare-void");

    let tiny = root.join("configs").join("synth-tiny.json");
    let mut runs = Vec::new();
    for (i, (variant, name)) in [("P+L+M+R", "struct-mdc"), ("P", "kbnet")].into_iter().enumerate() {
        let t = stage(
            4,
            &format!("training {} ({}/2) with configs/synth-tiny.json on the CPU (cargo xtask train)", if i == 0 { "Struct-MDC, P+L+M+R" } else { "the KBNet baseline, P" }, i + 1),
        );
        let run_dir = out.join("runs").join(name);
        let mut args: Vec<String> = vec![
            "train".into(),
            "--config".into(),
            tiny.display().to_string(),
            "--variant".into(),
            variant.into(),
            "--data".into(),
            prepared.display().to_string(),
            "--out".into(),
            run_dir.display().to_string(),
        ];
        if let Some(steps) = a.steps {
            args.extend(["--steps".into(), steps.to_string()]);
        }
        if run_dir.join("checkpoints").join("latest").exists() {
            eprintln!("    resuming the run in {}", run_dir.display());
            args.push("--resume".into());
        } else if run_dir.exists() {
            // A run interrupted before its first checkpoint: nothing to resume, start it again.
            eprintln!("    restarting the unfinished run in {}", run_dir.display());
            args.push("--force".into());
        }
        torch::structmdc(&args)?;
        runs.push(run_dir);
        done(t, &mut times, &format!("train {variant}"));
    }

    let t = stage(5, "evaluating both models and the classical mesh rows on the test sequence (cargo xtask eval --table)");
    let eval_dir = out.join("eval");
    let mut args: Vec<String> = vec!["eval".into(), "--data".into(), prepared.display().to_string(), "--checkpoints".into()];
    args.extend(runs.iter().map(|r| latest_checkpoint(r)));
    args.extend(["--table".into(), "--out".into(), eval_dir.display().to_string()]);
    torch::structmdc(&args)?;
    done(t, &mut times, "eval");

    eprintln!("\n==> demo finished");
    for (name, s) in &times {
        eprintln!("    {name:<16} {s:>7.1} s");
    }
    eprintln!("    data        {}", synth.out.display());
    eprintln!("    prepared    {}", prepared.display());
    eprintln!("    runs        {} (loss_curve.png, train_log.jsonl, checkpoints/)", out.join("runs").display());
    eprintln!("    evaluation  {} (table.md, figures/*.png, figures/*/*.ply, per_frame/)", eval_dir.display());
    Ok(())
}

/// The folder named by `RUN/checkpoints/latest` (falls back to the run folder's checkpoints).
fn latest_checkpoint(run: &Path) -> String {
    let ck = run.join("checkpoints");
    match std::fs::read_to_string(ck.join("latest")) {
        Ok(name) => ck.join(name.trim()).display().to_string(),
        Err(_) => ck.display().to_string(),
    }
}
