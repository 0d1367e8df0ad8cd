//! `cargo xtask ablation`: the paper's ablation (Table IV: P, P+L, P+L+M, P+L+M+R) at a scale two
//! CPU cores can train. It renders a fixed synthetic benchmark, prepares it, trains every variant
//! with the same budget for each seed (and, as an upper bound, Struct-MDC supervised by ground
//! truth), runs the training diagnostics, evaluates each seed on the held-out test sequences and
//! prints the table with the mean and spread over seeds. Every stage is resumable: a second run
//! reuses what is finished (each stage's own resume, or a stamp written after it succeeded); a
//! training run whose checkpoint was trained under another configuration is trained afresh, said
//! on stderr ([`train_resuming`]).

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::{setup, torch};

#[derive(clap::Args, Debug)]
pub struct AblationArgs {
    /// The ablation's configuration (benchmark, training, seeds): the VOID-like benchmark by default;
    /// `configs/synth-small.json` is the first one (wide rooms, little motion), kept for comparison.
    #[arg(long, default_value = "configs/synth-void.json")]
    pub config: PathBuf,
    /// Seeds to train each variant with (default: the configuration's).
    #[arg(long)]
    pub seeds: Option<u64>,
    /// Where everything goes.
    #[arg(long, default_value = "data/ablation")]
    pub out: PathBuf,
    /// Seeds trained at once, sharing the configuration's training threads (`train.threads /
    /// jobs` each, at least 1; a line a checkpoint instead of progress bars); default: the
    /// configuration's `jobs`, else 1.
    /// The ablation's small tensors keep a second thread half idle: on two cores the 3 seeds of
    /// configs/synth-small.json as 3 one-thread jobs trained in 88 minutes, where one 2-thread
    /// training after another took about 48 minutes a seed (2.5 hours for three, dev build). The
    /// rounding differs with the thread count, so a seed's numbers depend on it (a resume may
    /// change it).
    #[arg(long)]
    pub jobs: Option<u64>,
}

/// The training threads of each of `jobs` trainings run at once: the configuration's `threads`
/// shared among them, at least one each.
fn threads_per_job(threads: u64, jobs: u64) -> u64 {
    (threads / jobs.max(1)).max(1)
}

/// One trained model of the table.
struct Run {
    /// The row's name in the ablation table.
    label: String,
    variant: String,
    supervised: bool,
    /// Fields of the training configuration's `model` this run sets (an `extra_runs` entry's
    /// `model`: e.g. another output head); `None` for the paper's rows.
    model: Option<Value>,
    /// Top-level fields of the training configuration it sets (an `extra_runs` entry's `train`:
    /// e.g. `pose_source`, `fill_mode`).
    train: Option<Value>,
}

impl Run {
    /// Whether its photometric loss takes the pose network's poses (not the data set's), given the
    /// training configuration all runs share.
    fn uses_pose_network(&self, shared: &Value) -> bool {
        takes_pose_network_poses(self.train.as_ref(), shared)
    }

    /// The run's folder name under `runs/seed-N/`.
    fn folder(&self) -> String {
        match (self.supervised, self.model.is_some() || self.train.is_some()) {
            (true, _) => format!("{}-supervised", slug(&self.variant)),
            (false, true) => slug(&self.label),
            (false, false) => slug(&self.variant),
        }
    }
}

/// Whether an eval row is a classical dense row: a CDT sketch with the nearest fill outside its
/// hull (the rows the networks are judged against).
pub(crate) fn is_classical_dense_row(name: &str) -> bool {
    name.starts_with("CDT") && name.contains("+ nearest fill")
}

/// A row label for the CDT residual correction of run `label`'s predictions (eval `--cdt-residual`).
fn corrected_label(label: &str) -> String {
    format!("{label} + CDT residual correction")
}

fn field<'a>(v: &'a Value, path: &str, key: &str) -> Result<&'a Value> {
    v.get(key).with_context(|| format!("{path}: no \"{key}\""))
}

fn as_arg(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Writes `text` to `path` through a temporary file in its folder.
pub(crate) fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

/// Runs `run` unless `stamp` holds exactly `wanted` (the stamp is removed first and written after
/// success, so an interrupted stage is never taken for a finished one).
pub(crate) fn stamped(stamp: &Path, wanted: &str, what: &str, run: impl FnOnce() -> Result<()>) -> Result<()> {
    if std::fs::read_to_string(stamp).ok().as_deref() == Some(wanted) {
        eprintln!("    already done: {what}");
        return Ok(());
    }
    let _ = std::fs::remove_file(stamp);
    run()?;
    write_atomic(stamp, wanted)
}

fn slug(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' }).collect()
}

/// Mean and sample standard deviation (0 for one value).
fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 { v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (mean, var.sqrt())
}

pub fn run(a: AblationArgs) -> Result<()> {
    let t_all = Instant::now();
    let root = setup::project_root();
    let abs = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { root.join(p) };
    let (cfg_path, out) = (abs(&a.config), abs(&a.out));
    let text = std::fs::read_to_string(&cfg_path).with_context(|| format!("reading {}", cfg_path.display()))?;
    let cfg: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", cfg_path.display()))?;
    let p = cfg_path.display().to_string();
    let synth = field(&cfg, &p, "synth")?;
    let offset = as_arg(field(field(&cfg, &p, "prepare")?, &p, "offset")?);
    let seeds = a.seeds.unwrap_or(field(&cfg, &p, "seeds")?.as_u64().context("seeds: a number")?);
    if seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let variants: Vec<String> = field(&cfg, &p, "variants")?
        .as_array()
        .context("variants: a list")?
        .iter()
        .map(|v| v.as_str().map(String::from).context("variants: names such as \"P+L\""))
        .collect::<Result<_>>()?;
    let supervised_bound = cfg.get("supervised_bound").and_then(Value::as_bool).unwrap_or(false);
    // Runs beside the paper's rows: `{"label": ..., "variant": ..., "model": {fields}, "train":
    // {fields}}`, trained unsupervised like them.
    let extra_runs: Vec<Run> = match cfg.get("extra_runs") {
        None => Vec::new(),
        Some(v) => v
            .as_array()
            .context("extra_runs: a list")?
            .iter()
            .map(|r| {
                let text =
                    |k: &str| r.get(k).and_then(Value::as_str).map(String::from).with_context(|| format!("extra_runs: each needs \"{k}\""));
                Ok(Run {
                    label: text("label")?,
                    variant: text("variant")?,
                    supervised: false,
                    model: r.get("model").cloned(),
                    train: r.get("train").cloned(),
                })
            })
            .collect::<Result<_>>()?,
    };
    // Also score each run with the CDT residual correction (eval --cdt-residual).
    let cdt_residual = cfg.get("eval").and_then(|e| e.get("cdt_residual")).and_then(Value::as_bool).unwrap_or(false);
    let crop_margin = as_arg(cfg.get("eval").and_then(|e| e.get("crop_margin")).unwrap_or(&json!(0)));
    // Which checkpoint of each run is scored (structmdc eval --run-checkpoint).
    let run_checkpoint = as_arg(cfg.get("eval").and_then(|e| e.get("run_checkpoint")).unwrap_or(&json!("latest")));
    let mut train = field(&cfg, &p, "train")?.clone();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    // The release binary: 1.15-1.24x as many training steps an hour as the dev profile here (its data loader is
    // optimised too), built once, so editing the tree mid-ablation changes no stage's binary.
    eprintln!("\n==> ablation: building the release structmdc it runs (cargo xtask build)");
    let t_build = Instant::now();
    let bin = torch::release_copy()?;
    let build_s = t_build.elapsed().as_secs_f64();
    let mut times: Vec<(String, f64)> = vec![("build".into(), build_s)];
    let stage = |n: usize, what: &str| {
        eprintln!("\n==> ablation [{n}/5] {what}");
        Instant::now()
    };

    let t = stage(1, "rendering the synthetic benchmark in VOID's layout (structmdc synth-void)");
    let void = out.join("void");
    let mut synth_args = vec!["synth-void".to_string(), "--out".into(), void.display().to_string()];
    for key in ["sequences", "frames", "size", "seed", "density", "noise"] {
        synth_args.extend([format!("--{key}"), as_arg(field(synth, &p, key)?)]);
    }
    // Optional: the test rooms named (`"51-63"`), when the benchmark has grown past them.
    if let Some(test) = synth.get("test_sequences") {
        synth_args.extend(["--test-sequences".to_string(), as_arg(test)]);
    }
    // Optional: the rooms and walk (`"void-like"`; the first benchmark's `wide` otherwise).
    if let Some(style) = synth.get("style") {
        synth_args.extend(["--style".to_string(), as_arg(style)]);
    }
    // synth-void measures the signal of the pairs prepare-void will make (void_150/signal.md).
    synth_args.extend(["--pair-offset".to_string(), offset.clone()]);
    let wanted = serde_json::to_string(&synth_args)?;
    std::fs::create_dir_all(&void)?;
    stamped(&void.join(".ablation-synth.json"), &wanted, "the benchmark is rendered", || {
        bin.run(synth_args.iter().map(String::as_str).chain(["--force"]))
    })?;
    times.push(("synth-void".into(), t.elapsed().as_secs_f64()));

    let t = stage(2, "preparing it: features, structural sketches, triplets (structmdc prepare-void)");
    let prepared = out.join("prepared");
    let (void_arg, prepared_arg) = (void.display().to_string(), prepared.display().to_string());
    bin.run(["prepare-void", "--root", &void_arg, "--density", "150", "--out", &prepared_arg, "--offset", &offset])?;
    times.push(("prepare-void".into(), t.elapsed().as_secs_f64()));

    // The training configuration every run shares, written once beside the runs.
    train["data"] = json!(prepared);
    let jobs = match a.jobs {
        Some(j) => j,
        None => cfg.get("jobs").map(|j| j.as_u64().with_context(|| format!("{p}: jobs: a whole number"))).transpose()?.unwrap_or(1),
    }
    .clamp(1, seeds);
    if jobs > 1 {
        let threads = threads_per_job(train.get("threads").and_then(Value::as_u64).unwrap_or(1), jobs);
        train["threads"] = json!(threads);
        // Interleaved progress bars are unreadable: train prints a line a checkpoint instead; the
        // logs and curves are written as always.
        train["progress"] = json!(false);
        eprintln!("    {jobs} seeds at once, {threads} training thread(s) each");
    }
    let train_cfg = out.join("train_config.json");
    write_atomic(&train_cfg, &(serde_json::to_string_pretty(&train)? + "\n"))?;
    let mut runs: Vec<Run> =
        variants.iter().map(|v| Run { label: v.clone(), variant: v.clone(), supervised: false, model: None, train: None }).collect();
    runs.extend(extra_runs);
    if supervised_bound {
        runs.push(Run {
            label: "P+L+M+R, supervised by ground truth (upper bound)".into(),
            variant: "P+L+M+R".into(),
            supervised: true,
            model: None,
            train: None,
        });
    }
    let run_dir = |seed: u64, r: &Run| out.join("runs").join(format!("seed-{seed}")).join(r.folder());

    let t = stage(3, &format!("training {} model(s) x {seeds} seed(s) with one budget (structmdc train)", runs.len()));
    let train_arg = train_cfg.display().to_string();
    let warmup = cfg.get("pose_warmup");
    // One seed's warm-up and runs, in order (a seed's runs need its warm-up).
    let train_seed = |seed: u64| -> Result<()> {
        let seed_dir = out.join("runs").join(format!("seed-{seed}"));
        // The pose network's warm-up, shared by this seed's unsupervised runs (see PoseOnMesh).
        let unsupervised_cfg = match warmup {
            None => train_arg.clone(),
            Some(w) => {
                let dir = seed_dir.join("pose-warmup");
                let variant = field(w, &p, "variant")?.as_str().context("pose_warmup.variant: a name such as \"P+L+M\"")?;
                let steps = field(w, &p, "steps")?.as_u64().context("pose_warmup.steps: a number")?;
                let mut warm = train.clone();
                warm["steps"] = json!(steps);
                warm["lr_schedule"] = field(w, &p, "lr_schedule")?.clone();
                warm["checkpoint_every"] = json!(steps.div_ceil(4).max(1));
                warm["validate_every"] = json!(0);
                warm["validate_at_start"] = json!(false);
                let warm_cfg = seed_dir.join("pose-warmup.json");
                std::fs::create_dir_all(&seed_dir)?;
                write_atomic(&warm_cfg, &(serde_json::to_string_pretty(&warm)? + "\n"))?;
                eprintln!("    seed {seed}: pose network warm-up on the mesh depth, {steps} steps -> {}", dir.display());
                let warm_arg = warm_cfg.display().to_string();
                train_one(&bin, &dir, &warm_arg, variant, seed, "pose-on-mesh")?;
                let latest =
                    std::fs::read_to_string(dir.join("checkpoints").join("latest")).context("the warm-up left no checkpoints/latest")?;
                let mut with_pose = train.clone();
                with_pose["pose_init"] = json!(dir.join("checkpoints").join(latest.trim()));
                let path = seed_dir.join("train_config.json");
                write_atomic(&path, &(serde_json::to_string_pretty(&with_pose)? + "\n"))?;
                path.display().to_string()
            }
        };
        for r in &runs {
            let dir = run_dir(seed, r);
            eprintln!("    seed {seed}: {} -> {}", r.label, dir.display());
            let mut config = if r.supervised { train_arg.clone() } else { unsupervised_cfg.clone() };
            if r.model.is_some() || r.train.is_some() {
                // The seed's configuration with this run's fields, written beside it.
                let mut c: Value = serde_json::from_str(&std::fs::read_to_string(&config).with_context(|| format!("reading {config}"))?)?;
                if let Some(fields) = &r.model {
                    let model =
                        c.get_mut("model").and_then(Value::as_object_mut).context("train.model: an object (extra_runs set its fields)")?;
                    for (k, v) in fields.as_object().context("extra_runs: model must be an object")? {
                        model.insert(k.clone(), v.clone());
                    }
                }
                if let Some(fields) = &r.train {
                    let top = c.as_object_mut().context("train: an object")?;
                    for (k, v) in fields.as_object().context("extra_runs: train must be an object")? {
                        top.insert(k.clone(), v.clone());
                    }
                }
                std::fs::create_dir_all(&seed_dir)?;
                let path = seed_dir.join(format!("{}.json", r.folder()));
                write_atomic(&path, &(serde_json::to_string_pretty(&c)? + "\n"))?;
                config = path.display().to_string();
            }
            let config = &config;
            let supervision = if r.supervised { "ground-truth" } else { "unsupervised" };
            train_one(&bin, &dir, config, &r.variant, seed, supervision)?;
        }
        Ok(())
    };
    // `jobs` workers take the next seed until none is left.
    let next_seed = std::sync::atomic::AtomicU64::new(0);
    let worker = || -> Result<()> {
        loop {
            let seed = next_seed.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            if seed >= seeds {
                return Ok(());
            }
            train_seed(seed).with_context(|| format!("training seed {seed}"))?;
        }
    };
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..jobs).map(|_| s.spawn(worker)).collect();
        workers.into_iter().try_for_each(|w| w.join().unwrap_or_else(|_| bail!("a training worker panicked")))
    })?;
    times.push(("train".into(), t.elapsed().as_secs_f64()));

    let t = stage(4, "diagnostics of every unsupervised run: pose error, photometric floor (structmdc diagnose)");
    let mut diagnostics = Vec::new();
    // The runs whose poses come from the pose network, for the pose table: (label, folder).
    let mut pose_runs: Vec<(String, PathBuf)> = Vec::new();
    for seed in 0..seeds {
        let warm = warmup.map(|_| out.join("runs").join(format!("seed-{seed}")).join("pose-warmup"));
        if let Some(w) = &warm {
            pose_runs.push((POSE_WARMUP_LABEL.to_string(), w.clone()));
        }
        pose_runs.extend(runs.iter().filter(|r| !r.supervised && r.uses_pose_network(&train)).map(|r| (r.label.clone(), run_dir(seed, r))));
        for dir in warm.into_iter().chain(runs.iter().filter(|r| !r.supervised).map(|r| run_dir(seed, r))) {
            let latest = std::fs::read_to_string(dir.join("checkpoints").join("latest")).unwrap_or_default();
            let ddir = dir.join("diagnostics");
            std::fs::create_dir_all(&ddir)?;
            let (d, r_arg) = (prepared_arg.clone(), dir.display().to_string());
            stamped(&ddir.join(".ablation-stamp"), latest.trim(), &format!("diagnostics of {}", dir.display()), || {
                bin.run(["diagnose", "--data", &d, "--run", &r_arg])
            })?;
            diagnostics.push(ddir.join("diagnostics.png"));
        }
    }
    times.push(("diagnose".into(), t.elapsed().as_secs_f64()));

    let t = stage(5, "evaluating every seed on the held-out test sequences (structmdc eval)");
    let mut summaries = Vec::new();
    for seed in 0..seeds {
        let eval_dir = out.join("eval").join(format!("seed-{seed}"));
        std::fs::create_dir_all(&eval_dir)?;
        let dirs: Vec<PathBuf> = runs.iter().map(|r| run_dir(seed, r)).collect();
        // What this evaluation saw: each run's newest checkpoint, and the rule that picked one.
        let mut latest: Vec<String> = dirs
            .iter()
            .map(|d| std::fs::read_to_string(d.join("checkpoints").join("latest")).map(|s| format!("{}:{}", d.display(), s.trim())))
            .collect::<std::io::Result<_>>()
            .context("a run without checkpoints/latest")?;
        latest.push(format!("run checkpoint: {run_checkpoint}"));
        let mut args: Vec<String> =
            ["eval", "--data", &prepared_arg, "--table", "--crop-margin", &crop_margin, "--run-checkpoint", &run_checkpoint]
                .map(String::from)
                .to_vec();
        if cdt_residual {
            args.push("--cdt-residual".into());
            latest.push("cdt residual".into());
        }
        args.extend(["--out".into(), eval_dir.display().to_string(), "--checkpoints".into()]);
        args.extend(dirs.iter().map(|d| d.display().to_string()));
        stamped(&eval_dir.join(".ablation-stamp"), &latest.join("\n"), &format!("evaluation of seed {seed}"), || bin.run(&args))?;
        let path = eval_dir.join("summary.json");
        let summary: Value = serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?)
            .with_context(|| format!("{}: not JSON", path.display()))?;
        summaries.push(summary);
    }
    times.push(("eval".into(), t.elapsed().as_secs_f64()));

    let table = aggregate(&runs, &summaries)?;
    let wall = t_all.elapsed().as_secs_f64();
    let pose_rows = pose_rows(&pose_runs)?;
    let signal_path = void.join("void_150").join("signal.md");
    let signal =
        std::fs::read_to_string(&signal_path).with_context(|| format!("reading {} (synth-void writes it)", signal_path.display()))?;
    let md = format!(
        "## The benchmark's signal\n\nFrom the benchmark's ground truth (synth-void --pair-offset {offset}): \
         the median image motion of a training pair, the part no rotation reproduces, the warp's shift per metre of depth error, \
         and the photometric loss at the true warp and its rise when that warp is moved by 1 px.\n\n{signal}\n## The ablation\n\n{}{}\n{}",
        main_rows_poses(&train),
        render(&table, seeds, wall, &times, &run_checkpoint),
        render_poses(&pose_rows)
    );
    write_atomic(&out.join("ablation.md"), &md)?;
    let report = json!({
        "config": cfg_path, "seeds": seeds, "wall_s": wall,
        "stages": times.iter().map(|(n, s)| json!({"stage": n, "seconds": s})).collect::<Vec<_>>(),
        "rows": table.iter().map(|r| json!({
            "method": r.name, "mae_mm": r.mae, "rmse_mm": r.rmse, "imae_per_km": r.imae, "irmse_per_km": r.irmse,
            "mae_in_hull_mm": r.mae_in_hull, "mae_outside_hull_mm": r.mae_outside_hull, "in_hull_percent": r.in_hull_percent,
        })).collect::<Vec<_>>(),
        "diagnostics": diagnostics,
    });
    write_atomic(&out.join("ablation.json"), &(serde_json::to_string_pretty(&report)? + "\n"))?;
    println!("{md}");
    eprintln!(
        "==> ablation finished in {wall:.0} s: {} (table), runs/seed-*/*/loss_curve.png, runs/seed-*/*/diagnostics/diagnostics.png",
        out.join("ablation.md").display()
    );
    Ok(())
}

/// `structmdc train --config CONFIG --variant V --seed S --supervision SUP --out DIR`, kept up to
/// date by [`train_resuming`].
fn train_one(bin: &torch::Structmdc, dir: &Path, config: &str, variant: &str, seed: u64, supervision: &str) -> Result<()> {
    let seed = seed.to_string();
    let mut all: Vec<String> =
        ["train", "--config", config, "--variant", variant, "--seed", &seed, "--supervision", supervision].map(String::from).to_vec();
    all.extend(["--out".into(), dir.display().to_string()]);
    train_resuming(bin, dir, &all)
}

/// `structmdc train`'s exit status for a resume refused because the configuration changed
/// (`EXIT_RESUME_REFUSED` in crates/cli/src/report.rs).
const EXIT_RESUME_REFUSED: i32 = 3;

/// Runs `structmdc train <args>` over the run folder `dir`, keeping it up to date: a new folder is
/// trained; a folder with a checkpoint is resumed (`--resume`), and when train refuses that because
/// the checkpoint was trained under another configuration (it names the fields, and has written
/// nothing) the run is trained afresh (`--force`), said on stderr; a folder stopped before its
/// first checkpoint starts again. What may change on a resume is decided by train alone
/// (`structmdc_train::resume`), never copied here.
pub(crate) fn train_resuming(bin: &torch::Structmdc, dir: &Path, args: &[String]) -> Result<()> {
    let with = |flag: &str| args.iter().cloned().chain([flag.to_string()]).collect::<Vec<_>>();
    if dir.join("checkpoints").join("latest").exists() {
        eprintln!("    resuming the run in {}", dir.display());
        let status = bin.status(with("--resume"))?;
        if status.success() {
            return Ok(());
        }
        if status.code() != Some(EXIT_RESUME_REFUSED) {
            bail!("structmdc exited with {status}");
        }
        eprintln!("    the run in {} was trained with another configuration (above): training it afresh (--force)", dir.display());
        return bin.run(with("--force"));
    }
    if dir.exists() {
        // A run interrupted before its first checkpoint: nothing to resume, start it again.
        eprintln!("    restarting the unfinished run in {}", dir.display());
        return bin.run(with("--force"));
    }
    bin.run(args)
}

/// A row of the ablation table: per-seed values of each metric.
struct Row {
    name: String,
    /// Per seed, the checkpoint a model row scored (`step-N`, from summary.json's `step`).
    scored: Vec<String>,
    mae: Vec<f64>,
    rmse: Vec<f64>,
    imae: Vec<f64>,
    irmse: Vec<f64>,
    /// Where the error is (eval's `hull`): MAE inside the mesh's hull and outside it, and the
    /// percent of pixels inside.
    mae_in_hull: Vec<f64>,
    mae_outside_hull: Vec<f64>,
    in_hull_percent: Vec<f64>,
}

/// Rows by method over the seeds' summaries: the models by the runs' order (their names in each
/// summary carry the seed's run folder), then their CDT-residual rows in the same order when eval
/// scored them, the classical rows by name.
fn aggregate(runs: &[Run], summaries: &[Value]) -> Result<Vec<Row>> {
    let mut rows: Vec<Row> = Vec::new();
    for s in summaries {
        let methods = s["methods"].as_array().context("summary.json: no methods")?;
        for (i, m) in methods.iter().enumerate() {
            let corrected = m["cdt_residual"].as_bool().unwrap_or(false);
            let run = if i < runs.len() {
                Some(runs[i].label.clone())
            } else if corrected && i < 2 * runs.len() {
                Some(corrected_label(&runs[i - runs.len()].label))
            } else {
                None
            };
            let name = run.clone().unwrap_or_else(|| m["name"].as_str().unwrap_or("?").to_string());
            // The training step of the checkpoint a model row scored (summary.json's `step`).
            // "raw": the run's raw weights beside their average won on validation.
            let raw = if m["checkpoint"].as_str().is_some_and(|c| c.ends_with("model_raw.safetensors")) { " raw" } else { "" };
            let scored = run.is_some().then(|| m["step"].as_u64().map(|s| format!("step-{s}{raw}"))).flatten();
            let e = &m["metrics"]["mean"];
            let get = |k: &str| e[k].as_f64().unwrap_or(f64::NAN);
            // Absent (no pixel of a frame there, or a summary from before the split): NaN, "n/a".
            let hull = &m["hull"];
            let hull_mae = |part: &str| hull[part]["mean"]["mae_mm"].as_f64().unwrap_or(f64::NAN);
            let row = match rows.iter_mut().position(|r| r.name == name) {
                Some(j) => &mut rows[j],
                None => {
                    rows.push(Row {
                        name,
                        scored: vec![],
                        mae: vec![],
                        rmse: vec![],
                        imae: vec![],
                        irmse: vec![],
                        mae_in_hull: vec![],
                        mae_outside_hull: vec![],
                        in_hull_percent: vec![],
                    });
                    rows.last_mut().unwrap()
                }
            };
            row.scored.extend(scored);
            row.mae.push(get("mae_mm"));
            row.rmse.push(get("rmse_mm"));
            row.imae.push(get("imae_per_km"));
            row.irmse.push(get("irmse_per_km"));
            row.mae_in_hull.push(hull_mae("inside"));
            row.mae_outside_hull.push(hull_mae("outside"));
            row.in_hull_percent.push(hull["mean_inside_percent"].as_f64().unwrap_or(f64::NAN));
        }
    }
    Ok(rows)
}

/// The pose table's name for the pose network's warm-up.
const POSE_WARMUP_LABEL: &str = "pose warm-up (on the mesh depth)";

/// One row of the pose table: a run's pose network at its last diagnosed checkpoint, per seed.
#[derive(Debug, Default, PartialEq)]
struct PoseRow {
    name: String,
    rotation_error_deg: Vec<f64>,
    true_rotation_deg: Vec<f64>,
    direction_error_deg: Vec<f64>,
    photometric_its_poses: Vec<f64>,
    photometric_true_poses: Vec<f64>,
}

/// The pose table's rows, in the order of `runs` (label, run folder), seeds of one label together,
/// from each folder's `diagnostics/diagnostics.json` (`structmdc diagnose`): its last record.
fn pose_rows(runs: &[(String, PathBuf)]) -> Result<Vec<PoseRow>> {
    let mut rows: Vec<PoseRow> = Vec::new();
    for (label, dir) in runs {
        let path = dir.join("diagnostics").join("diagnostics.json");
        let d: Value = serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?)
            .with_context(|| format!("{}: not JSON", path.display()))?;
        let num = |v: Option<&Value>| v.and_then(Value::as_f64).unwrap_or(f64::NAN);
        let last = d.get("records").and_then(Value::as_array).and_then(|r| r.last()).cloned().unwrap_or(Value::Null);
        let i = match rows.iter().position(|r| &r.name == label) {
            Some(i) => i,
            None => {
                rows.push(PoseRow { name: label.clone(), ..Default::default() });
                rows.len() - 1
            }
        };
        let row = &mut rows[i];
        row.rotation_error_deg.push(num(last.pointer("/pose/rotation_deg")));
        row.true_rotation_deg.push(num(d.pointer("/true_motion/rotation_deg")));
        row.direction_error_deg.push(num(last.pointer("/pose/translation_angle_deg")));
        row.photometric_its_poses.push(num(last.pointer("/photometric/true_depth_pred_pose")));
        row.photometric_true_poses.push(num(d.get("photometric_floor")));
    }
    Ok(rows)
}

/// Whether a run whose own training fields are `own` (an `extra_runs` entry's `train`) takes the
/// pose network's poses, given the training configuration all runs share.
fn takes_pose_network_poses(own: Option<&Value>, shared: &Value) -> bool {
    let source = own.and_then(|t| t.get("pose_source")).or(shared.get("pose_source"));
    source.and_then(Value::as_str) != Some("ground-truth")
}

/// Which poses the paper's rows (P to P+L+M+R) trained with: a sentence for ablation.md.
fn main_rows_poses(shared: &Value) -> String {
    if takes_pose_network_poses(None, shared) {
        "The unsupervised rows P, P+L, P+L+M and P+L+M+R train with the pose network's poses.\n\n".into()
    } else {
        "The unsupervised rows P, P+L, P+L+M and P+L+M+R train with the data set's poses (`pose_source: ground-truth`); \
         the rows that name the pose network train with its poses.\n\n"
            .into()
    }
}

/// The pose table (means over seeds): how far the pose network's poses are from the truth, and
/// what the photometric loss makes of them with the true depth.
fn render_poses(rows: &[PoseRow]) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let cell = |v: &[f64], digits: usize| {
        if v.is_empty() || v.iter().any(|x| x.is_nan()) {
            "n/a".to_string()
        } else {
            format!("{:.digits$}", mean_sd(v).0)
        }
    };
    let mut s = String::from(
        "\n## The pose network\n\nAt each run's last checkpoint (structmdc diagnose on training triplets, means over seeds); \
         the photometric loss with the true depth, under the network's poses and under the true ones.\n\n\
         | Run | rotation error [deg] | true rotation [deg] | translation direction error [deg] | photometric, its poses | photometric, true poses |\n\
         |:---|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            r.name,
            cell(&r.rotation_error_deg, 2),
            cell(&r.true_rotation_deg, 2),
            cell(&r.direction_error_deg, 1),
            cell(&r.photometric_its_poses, 3),
            cell(&r.photometric_true_poses, 3)
        );
    }
    s
}

fn render(rows: &[Row], seeds: u64, wall: f64, times: &[(String, f64)], run_checkpoint: &str) -> String {
    let missing = |v: &[f64]| v.is_empty() || v.iter().any(|x| x.is_nan());
    let cell = |v: &[f64]| {
        if missing(v) {
            return "n/a".to_string();
        }
        let (m, sd) = mean_sd(v);
        format!("{m:.1} ± {sd:.1}")
    };
    // The share inside the hull is the test frames' and the row's coverage, not the seed's.
    let share = |v: &[f64]| if missing(v) { "n/a".to_string() } else { format!("{:.1}", mean_sd(v).0) };
    let mut s = String::from(
        "| Method | MAE [mm] | RMSE [mm] | iMAE [1/km] | iRMSE [1/km] | MAE in hull [mm] | MAE outside hull [mm] | in hull [%] |\n\
         |:---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.name,
            cell(&r.mae),
            cell(&r.rmse),
            cell(&r.imae),
            cell(&r.irmse),
            cell(&r.mae_in_hull),
            cell(&r.mae_outside_hull),
            share(&r.in_hull_percent)
        );
    }
    s += &format!(
        "\nMean ± sample standard deviation over {seeds} seed(s), held-out test sequences. Hull: the pixels the frame's CDT \
         sketch covers (mesh depth > 0); in hull: the share of valid pixels there.\n"
    );
    let scored: Vec<String> = rows.iter().filter(|r| !r.scored.is_empty()).map(|r| format!("{} {}", r.name, r.scored.join(", "))).collect();
    if !scored.is_empty() {
        s += &format!("Checkpoints scored ({run_checkpoint}, per seed): {}.\n", scored.join("; "));
    }
    let mae = |name: &str| rows.iter().find(|r| r.name == name).map(|r| mean_sd(&r.mae).0);
    // The best classical dense row: a CDT sketch with the nearest fill outside its hull.
    let dense = rows
        .iter()
        .filter(|r| is_classical_dense_row(&r.name) && !missing(&r.mae))
        .map(|r| (r.name.as_str(), mean_sd(&r.mae).0))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if let (Some(smdc), Some(kbnet)) = (mae("P+L+M+R"), mae("P")) {
        s += &format!("\nStruct-MDC / KBNet MAE: {:.3} (target <= 0.80; the paper 0.774).\n", smdc / kbnet);
    }
    if let Some((dense_name, d)) = dense {
        // Every trained row (the paper's Struct-MDC first) against it.
        for r in rows.iter().filter(|r| !r.scored.is_empty() && !missing(&r.mae)) {
            let m = mean_sd(&r.mae).0;
            let name = if r.name == "P+L+M+R" { "Struct-MDC (P+L+M+R)" } else { r.name.as_str() };
            s += &format!(
                "{name} {} the best classical dense row ({dense_name}, {d:.1} mm): {m:.1} mm ({:+.1}).\n",
                if m < d { "beats" } else { "does not beat" },
                m - d
            );
        }
    }
    // The paper's four rows, in its order, when all are there.
    let paper: Option<Vec<&Row>> = ["P", "P+L", "P+L+M", "P+L+M+R"].iter().map(|v| rows.iter().find(|r| r.name == *v)).collect();
    if let Some(paper) = paper {
        let means: Vec<f64> = paper.iter().map(|r| mean_sd(&r.mae).0).collect();
        let holds = means.windows(2).all(|w| w[1] < w[0]);
        let seq: Vec<String> = paper.iter().zip(&means).map(|(r, m)| format!("{} {m:.1}", r.name)).collect();
        s += &format!(
            "Ordering P > P+L > P+L+M > P+L+M+R in MAE: {} ({}).\n",
            if holds { "holds" } else { "does not hold" },
            seq.join(", ")
        );
        // Seed by seed (the rows' seeds are the summaries', in order).
        let seeds_held = (0..seeds as usize)
            .filter(|&i| {
                let m: Option<Vec<f64>> = paper.iter().map(|r| r.mae.get(i).copied()).collect();
                m.is_some_and(|m| m.windows(2).all(|w| w[1] < w[0]))
            })
            .count();
        s += &format!("The ordering holds in {seeds_held} of {seeds} seed(s).\n");
    }
    let stages: Vec<String> = times.iter().map(|(n, t)| format!("{n} {t:.0} s")).collect();
    s += &format!("Wall time {wall:.0} s ({}).\n", stages.join(", "));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_share_the_training_threads() {
        assert_eq!(threads_per_job(2, 1), 2);
        assert_eq!(threads_per_job(2, 2), 1);
        assert_eq!(threads_per_job(2, 3), 1);
        assert_eq!(threads_per_job(8, 3), 2);
        assert_eq!(threads_per_job(4, 0), 4);
    }

    #[test]
    fn spread_is_the_sample_standard_deviation() {
        assert_eq!(mean_sd(&[2.0]), (2.0, 0.0));
        let (m, sd) = mean_sd(&[1.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((sd - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn rows_follow_the_runs_then_the_classical_names_and_targets_are_judged() {
        let runs: Vec<Run> = ["P", "P+L", "P+L+M", "P+L+M+R"]
            .iter()
            .map(|v| Run { label: v.to_string(), variant: v.to_string(), supervised: false, model: None, train: None })
            .collect();
        let summary = |maes: [f64; 5]| {
            let names = [
                "P (KBNet) [p/step-1200]",
                "P+L",
                "P+L+M",
                "P+L+M+R (Struct-MDC) [p-l-m-r/step-800]",
                "CDT, plane + nearest fill [all pixels]",
            ];
            // The training step of each row's checkpoint, as eval's summary.json gives it (none: a
            // checkpoint outside a training run, or a classical row).
            let steps = [json!(1200), Value::Null, Value::Null, json!(800), Value::Null];
            // Half the MAE inside the hull, twice it outside, 80% of the pixels inside.
            let hull = |m: f64| json!({"inside": {"mean": {"mae_mm": 0.5 * m}}, "outside": {"mean": {"mae_mm": 2.0 * m}}, "mean_inside_percent": 80.0});
            json!({"methods": names.iter().zip(maes).zip(steps).map(|((n, m), step)| json!({"name": n, "step": step, "metrics": {"mean": {"mae_mm": m, "rmse_mm": 2.0 * m, "imae_per_km": 1.0, "irmse_per_km": 1.0}}, "hull": hull(m)})).collect::<Vec<_>>()})
        };
        let rows = aggregate(&runs, &[summary([400.0, 380.0, 350.0, 300.0, 320.0]), summary([420.0, 390.0, 360.0, 310.0, 330.0])]).unwrap();
        assert_eq!(rows.len(), 5);
        assert_eq!(rows[0].name, "P");
        assert_eq!(rows[0].mae, [400.0, 420.0]);
        assert_eq!(rows[3].scored, ["step-800", "step-800"]);
        assert!(rows[1].scored.is_empty() && rows[4].scored.is_empty());
        let md = render(&rows, 2, 1.0, &[], "best-validation");
        assert!(md.contains("Checkpoints scored (best-validation, per seed): P step-1200, step-1200; P+L+M+R step-800, step-800."), "{md}");
        assert!(md.contains("| P | 410.0 ± 14.1 | 820.0 ± 28.3 | 1.0 ± 0.0 | 1.0 ± 0.0 | 205.0 ± 7.1 | 820.0 ± 28.3 | 80.0 |\n"), "{md}");
        assert!(md.starts_with("| Method | MAE [mm] | RMSE [mm] | iMAE [1/km] | iRMSE [1/km] | MAE in hull [mm] | MAE outside hull [mm] | in hull [%] |\n|:---|---:|---:|---:|---:|---:|---:|---:|\n"), "{md}");
        assert!(md.contains("Struct-MDC / KBNet MAE: 0.744"), "{md}");
        assert!(
            md.contains("Struct-MDC (P+L+M+R) beats the best classical dense row (CDT, plane + nearest fill [all pixels], 325.0 mm): 305.0 mm (-20.0).\n"),
            "{md}"
        );
        assert!(
            md.contains(
                "P does not beat the best classical dense row (CDT, plane + nearest fill [all pixels], 325.0 mm): 410.0 mm (+85.0).\n"
            ),
            "{md}"
        );
        assert!(md.contains("Ordering P > P+L > P+L+M > P+L+M+R in MAE: holds"), "{md}");
        assert!(md.contains("The ordering holds in 2 of 2 seed(s)."), "{md}");
        // The mean's ordering holds, seed 1's does not (P+L+M below P+L+M+R there).
        let rows = aggregate(&runs, &[summary([400.0, 380.0, 350.0, 300.0, 320.0]), summary([420.0, 390.0, 300.0, 310.0, 330.0])]).unwrap();
        let md = render(&rows, 2, 1.0, &[], "best-validation");
        assert!(md.contains("in MAE: holds") && md.contains("The ordering holds in 1 of 2 seed(s)."), "{md}");
        let rows = aggregate(&runs, &[summary([400.0, 420.0, 350.0, 330.0, 320.0])]).unwrap();
        let md = render(&rows, 1, 1.0, &[], "latest");
        assert!(md.contains("does not beat") && md.contains("does not hold"), "{md}");
    }

    #[test]
    fn corrected_rows_follow_their_runs_and_the_best_dense_row_is_the_lowest() {
        let runs = [
            Run { label: "P+L+M+R".into(), variant: "P+L+M+R".into(), supervised: false, model: None, train: None },
            Run {
                label: "P+L+M+R, head".into(),
                variant: "P+L+M+R".into(),
                supervised: false,
                model: Some(json!({"output_head": "mesh-residual"})),
                train: None,
            },
        ];
        assert_eq!(runs[1].folder(), "p-l-m-r--head");
        let metrics = |m: f64| json!({"mean": {"mae_mm": m, "rmse_mm": m, "imae_per_km": 1.0, "irmse_per_km": 1.0}});
        let row = |name: &str, m: f64, corrected: bool, step: Value| {
            let checkpoint = if name.ends_with(" raw]") { "runs/seed-0/x/checkpoints/step-20/model_raw.safetensors" } else { "runs/x" };
            json!({"name": name, "step": step, "checkpoint": checkpoint, "cdt_residual": corrected, "metrics": metrics(m)})
        };
        let summary = json!({"methods": [
            row("P+L+M+R (Struct-MDC) [seed-0/p-l-m-r/step-10]", 300.0, false, json!(10)),
            row("P+L+M+R (Struct-MDC) [seed-0/p-l-m-r--head/step-20 raw]", 250.0, false, json!(20)),
            row("P+L+M+R (Struct-MDC) + CDT residual [seed-0/p-l-m-r/step-10]", 280.0, true, json!(10)),
            row("P+L+M+R (Struct-MDC) + CDT residual [seed-0/p-l-m-r--head/step-20]", 245.0, true, json!(20)),
            row("CDT, plane + nearest fill [all pixels]", 270.0, false, Value::Null),
            row("CDT, image-linear + nearest fill [all pixels]", 260.0, false, Value::Null),
            row("CDT, image-linear [covered pixels]", 200.0, false, Value::Null),
        ]});
        let rows = aggregate(&runs, &[summary]).unwrap();
        let names: Vec<&str> = rows.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names[..4],
            ["P+L+M+R", "P+L+M+R, head", "P+L+M+R + CDT residual correction", "P+L+M+R, head + CDT residual correction"]
        );
        assert_eq!(
            (rows[1].scored.as_slice(), rows[3].scored.as_slice()),
            (["step-20 raw".to_string()].as_slice(), ["step-20".to_string()].as_slice())
        );
        let md = render(&rows, 1, 1.0, &[], "best-validation");
        let best = "the best classical dense row (CDT, image-linear + nearest fill [all pixels], 260.0 mm)";
        assert!(md.contains(&format!("Struct-MDC (P+L+M+R) does not beat {best}: 300.0 mm (+40.0).\n")), "{md}");
        assert!(md.contains(&format!("P+L+M+R, head + CDT residual correction beats {best}: 245.0 mm (-15.0).\n")), "{md}");
    }

    #[test]
    fn a_row_without_pixels_outside_the_hull_or_without_the_split_prints_n_a() {
        // The covered-pixels row has nothing outside the hull (eval's `outside.mean` is null); a
        // summary from before the split has no `hull` at all.
        let covered = json!({"name": "CDT, plane [covered pixels]", "metrics": {"mean": {"mae_mm": 10.0, "rmse_mm": 20.0, "imae_per_km": 1.0, "irmse_per_km": 2.0}},
            "hull": {"inside": {"mean": {"mae_mm": 10.0}}, "outside": {"mean": null}, "mean_inside_percent": 100.0}});
        let old = json!({"name": "old", "metrics": {"mean": {"mae_mm": 5.0, "rmse_mm": 6.0, "imae_per_km": 1.0, "irmse_per_km": 2.0}}});
        let rows = aggregate(&[], &[json!({"methods": [covered, old]})]).unwrap();
        let md = render(&rows, 1, 1.0, &[], "latest");
        assert!(
            md.contains("| CDT, plane [covered pixels] | 10.0 ± 0.0 | 20.0 ± 0.0 | 1.0 ± 0.0 | 2.0 ± 0.0 | 10.0 ± 0.0 | n/a | 100.0 |\n"),
            "{md}"
        );
        assert!(md.contains("| old | 5.0 ± 0.0 | 6.0 ± 0.0 | 1.0 ± 0.0 | 2.0 ± 0.0 | n/a | n/a | n/a |\n"), "{md}");
    }

    #[test]
    fn the_pose_table_takes_each_runs_last_record_and_averages_the_seeds() {
        let root = std::env::temp_dir().join(format!("structmdc-pose-table-{}", std::process::id()));
        let write = |name: &str, rot: f64, dir: f64, its: f64| {
            let d = root.join(name).join("diagnostics");
            std::fs::create_dir_all(&d).unwrap();
            let early =
                json!({"pose": {"rotation_deg": 99.0, "translation_angle_deg": 99.0}, "photometric": {"true_depth_pred_pose": 9.0}});
            let last = json!({"pose": {"rotation_deg": rot, "translation_angle_deg": dir}, "photometric": {"true_depth_pred_pose": its}});
            let v = json!({"true_motion": {"rotation_deg": 4.0}, "photometric_floor": 0.4, "records": [early, last]});
            std::fs::write(d.join("diagnostics.json"), v.to_string()).unwrap();
            root.join(name)
        };
        let runs = vec![
            ("warm".to_string(), write("w0", 3.0, 80.0, 1.2)),
            ("P".to_string(), write("p0", 2.0, 40.0, 0.6)),
            ("warm".to_string(), write("w1", 1.0, 60.0, 1.0)),
            ("P".to_string(), write("p1", 1.0, 20.0, 0.5)),
        ];
        let rows = pose_rows(&runs).unwrap();
        assert_eq!(rows.iter().map(|r| r.name.as_str()).collect::<Vec<_>>(), ["warm", "P"]);
        assert_eq!(rows[0].rotation_error_deg, [3.0, 1.0]);
        let md = render_poses(&rows);
        assert!(md.contains("| Run | rotation error [deg] | true rotation [deg] | translation direction error [deg] |"), "{md}");
        assert!(md.contains("| warm | 2.00 | 4.00 | 70.0 | 1.100 | 0.400 |"), "{md}");
        assert!(md.contains("| P | 1.50 | 4.00 | 30.0 | 0.550 | 0.400 |"), "{md}");
        // A run without its diagnostics is an error naming the file.
        let err = pose_rows(&[("x".to_string(), root.join("none"))]).unwrap_err().to_string();
        assert!(err.contains("diagnostics.json"), "{err}");
        std::fs::remove_dir_all(&root).unwrap();
        assert_eq!(render_poses(&[]), "");
    }

    #[test]
    fn a_run_on_the_data_sets_poses_has_no_pose_row() {
        let run = |train: Option<Value>| Run { label: "r".into(), variant: "P".into(), supervised: false, model: None, train };
        let shared = json!({"pose_source": "network"});
        assert!(run(None).uses_pose_network(&shared));
        assert!(!run(Some(json!({"pose_source": "ground-truth"}))).uses_pose_network(&shared));
        assert!(!run(None).uses_pose_network(&json!({"pose_source": "ground-truth"})));
        assert!(run(Some(json!({"pose_source": "network"}))).uses_pose_network(&json!({"pose_source": "ground-truth"})));
        assert!(main_rows_poses(&json!({"pose_source": "ground-truth"})).contains("the data set's poses"));
        assert!(main_rows_poses(&json!({})).contains("the pose network's poses"));
    }
}
