//! `cargo xtask demo`: the README's first command. On a fresh clone it provisions libtorch,
//! renders a small synthetic VOID-format data set, prepares it (features, structural sketches,
//! triplets), trains Struct-MDC (P+L+M+R) and the KBNet baseline (P) with a small budget
//! (configs/synth-tiny.json), evaluates both with the classical rows, prints the table and writes
//! the figures. A second run reuses every finished stage; a training run whose checkpoint was
//! trained under another configs/synth-tiny.json is trained afresh, said on stderr.

use anyhow::Result;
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

    let t = stage(2, "rendering a synthetic indoor RGB-D data set in VOID's layout (structmdc synth-void)");
    let void = out.join("void");
    let mut synth: Vec<String> = ["synth-void", "--out"].map(String::from).to_vec();
    synth.push(void.display().to_string());
    let (sequences, frames) = (a.sequences.to_string(), a.frames.to_string());
    synth.extend(
        ["--sequences", &sequences, "--frames", &frames, "--size", "160x120", "--seed", "0", "--density", "150", "--noise", "0.01"]
            .map(String::from),
    );
    // The demo's own data: regenerating over it (its stamp changed) is intended.
    let wanted = serde_json::to_string(&synth)?;
    let what = format!("{} is rendered", void.display());
    crate::ablation::stamped(&void.join(".demo-synth.json"), &wanted, &what, || {
        torch::structmdc(synth.iter().map(String::as_str).chain(["--force"]))
    })?;
    done(t, &mut times, "synth-void");

    let t = stage(3, "preparing it: detect corners and lines, sample depth, CDT mesh depth, triplets (structmdc prepare-void)");
    let prepared = out.join("prepared");
    let (void_arg, prepared_arg) = (void.display().to_string(), prepared.display().to_string());
    // Resumable by itself: frames already prepared with this configuration are kept.
    torch::structmdc(["prepare-void", "--root", &void_arg, "--density", "150", "--out", &prepared_arg, "--offset", "3"])?;
    done(t, &mut times, "prepare-void");

    let tiny = root.join("configs").join("synth-tiny.json");
    let mut runs = Vec::new();
    for (i, (variant, name)) in [("P+L+M+R", "struct-mdc"), ("P", "kbnet")].into_iter().enumerate() {
        let t = stage(
            4,
            &format!(
                "training {} ({}/2) with configs/synth-tiny.json on the CPU (structmdc train)",
                if i == 0 { "Struct-MDC, P+L+M+R" } else { "the KBNet baseline, P" },
                i + 1
            ),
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
        // A run of an earlier synth-tiny.json (another mdr_lr_scale, say) is trained afresh, said
        // on stderr: train refuses to resume it, its weights are not this configuration's.
        crate::ablation::train_resuming(&run_dir, &args)?;
        runs.push(run_dir);
        done(t, &mut times, &format!("train {variant}"));
    }

    let t = stage(5, "evaluating both models and the classical mesh rows on the test sequence (structmdc eval --table)");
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
    eprintln!("    data        {}", void.display());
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
