//! `cargo xtask gpu-check`: one prepared check of the CUDA binary for a machine with a GPU, made here
//! and run there. Such a machine may have no network and no Rust, but a PyTorch 2.11.0 with its CUDA
//! 13.0 libraries, and what is sent there must stay under 64 MiB and finish in under 10 minutes. So
//! the bundle holds the stripped CUDA binary (`cargo xtask build --cuda`), the parity fixtures
//! (`fixtures/official-small`), two small prepared synthetic sets (160x120 for a short training run
//! and a validation pass, 640x480 for training throughput at the paper's 448x608 crop), training
//! configurations derived from the repository's, and `run.sh` (with its stdlib-only helper
//! `report.py`), which finds a CUDA libtorch (`LIBTORCH`, or an installed torch wheel's `lib/`) and
//! runs every stage against it. Here, without a GPU, run.sh stops at its device check.

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use crate::{setup, torch};

/// run.sh's exit status when the binary loads but sees no CUDA device: the expected end on a machine
/// without a GPU (this one).
const EXIT_NO_DEVICE: i32 = 3;

/// What may be carried to a GPU machine.
const MAX_BUNDLE_BYTES: u64 = 64 << 20;

const RUN_SH: &str = include_str!("gpu_check/run.sh");
const REPORT_PY: &str = include_str!("gpu_check/report.py");

#[derive(clap::Args, Debug)]
pub struct GpuCheckArgs {
    /// Where the bundle, its data and the local run's results go.
    #[arg(long, default_value = "target/gpu-check")]
    pub out: PathBuf,
    /// Make the bundle only; don't run its run.sh here.
    #[arg(long)]
    pub no_run: bool,
    /// Run every stage of run.sh here on the CPU (shortened), to check the script itself where there is
    /// no GPU; results in OUT/rehearsal.
    #[arg(long, conflicts_with = "no_run")]
    pub rehearse: bool,
}

/// One synthetic set of the bundle: synth-void's and prepare-void's flags.
struct DataSet {
    name: &'static str,
    what: &'static str,
    size: &'static str,
    sequences: usize,
    frames: usize,
    offset: usize,
}

/// Small on purpose (the bundle's budget): the last sequence is the test split, the others train.
const SETS: &[DataSet] = &[
    DataSet { name: "small", what: "a short training run and validation", size: "160x120", sequences: 3, frames: 8, offset: 2 },
    DataSet { name: "paper", what: "training throughput at the 448x608 crop", size: "640x480", sequences: 2, frames: 7, offset: 1 },
];

fn stage(n: usize, what: &str) -> Instant {
    eprintln!("\n==> gpu-check [{n}/5] {what}");
    Instant::now()
}

fn done(t: Instant) {
    eprintln!("    ({:.1} s)", t.elapsed().as_secs_f64());
}

pub fn run(a: GpuCheckArgs) -> Result<()> {
    let root = setup::project_root();
    let out = if a.out.is_absolute() { a.out.clone() } else { root.join(&a.out) };

    let t = stage(1, "the CUDA libtorch and the CUDA binary (cargo xtask setup --cuda, build --cuda)");
    let bin = torch::build(true)?;
    done(t);

    let t = stage(2, "small synthetic data sets, rendered and prepared with that binary (on the CPU here)");
    let data = out.join("data");
    for set in SETS {
        make_set(&bin, &data, set)?;
    }
    done(t);

    let t = stage(3, "the bundle: stripped binary, parity fixtures, prepared sets, configurations, run.sh");
    let name = "structmdc-gpu-check";
    let dir = out.join(name);
    if dir.exists() {
        fs::remove_dir_all(&dir).with_context(|| format!("removing the old {}", dir.display()))?;
    }
    fs::create_dir_all(&dir)?;
    copy_stripped(&bin, &dir.join("structmdc"))?;
    copy_dir(&root.join("fixtures").join("official-small"), &dir.join("fixtures").join("official-small"))?;
    for set in SETS {
        copy_dir(&data.join(set.name).join("prepared"), &dir.join("data").join(set.name))?;
    }
    write_configs(&root, &dir.join("configs"))?;
    write_exec(&dir.join("run.sh"), RUN_SH)?;
    fs::write(dir.join("report.py"), REPORT_PY)?;
    fs::write(dir.join("BUNDLE.json"), serde_json::to_string_pretty(&manifest(&root, &bin)?)? + "\n")?;
    let tarball = out.join("bundle.tar.gz");
    let status = Command::new("tar")
        .arg("-czf")
        .arg(&tarball)
        .arg("-C")
        .arg(&out)
        .arg(name)
        .status()
        .context("running tar (needed to pack the bundle)")?;
    if !status.success() {
        bail!("tar failed ({status})");
    }
    let bytes = fs::metadata(&tarball)?.len();
    eprintln!("    {} ({:.1} MiB; unpacked in {})", tarball.display(), bytes as f64 / (1u64 << 20) as f64, dir.display());
    if bytes > MAX_BUNDLE_BYTES {
        bail!("{}: {bytes} bytes, over the 64 MiB that can be carried to a GPU machine", tarball.display());
    }
    done(t);

    eprintln!("\n==> gpu-check [4/5] on the GPU machine: tar -xzf bundle.tar.gz && {name}/run.sh (LIBTORCH=<CUDA libtorch> optional)");
    if a.no_run {
        eprintln!("    --no-run: not run here; the bundle is at {}", tarball.display());
        return Ok(());
    }
    let mut cmd = Command::new("bash");
    cmd.arg(dir.join("run.sh")).env("LIBTORCH", setup::cuda_dir()).env("GPU_CHECK_BUNDLE", &tarball);
    let results = if a.rehearse {
        stage(5, "run.sh here, every stage on the CPU (--rehearse: 2 training steps at the paper's size, 2 bench iterations)");
        // The CPU is many times slower than a GPU: a longer budget, shorter stages.
        cmd.env("GPU_CHECK_DEVICE", "cpu")
            .env("GPU_CHECK_PAPER_STEPS", "2")
            .env("GPU_CHECK_BENCH_ITERS", "2")
            .env("GPU_CHECK_BUDGET_S", "1500");
        out.join("rehearsal")
    } else {
        stage(5, "run.sh here, against target/libtorch-cuda (without a GPU it stops at the device check)");
        out.join("results")
    };
    let t = Instant::now();
    let status = cmd.env("GPU_CHECK_OUT", &results).status().context("running bash run.sh")?;
    done(t);
    match status.code() {
        Some(0) if a.rehearse => eprintln!("gpu-check: every stage of run.sh ran on the CPU; results in {}", results.display()),
        Some(0) => eprintln!("gpu-check: every stage ran on this machine's GPU; results in {}", results.display()),
        Some(EXIT_NO_DEVICE) => {
            eprintln!("gpu-check: stopped at the device check, as it must without a GPU; carry {} to a machine with one", tarball.display())
        }
        _ => bail!("run.sh failed ({status}); its log and results are in {}", results.display()),
    }
    Ok(())
}

/// Renders (`synth-void`) and prepares (`prepare-void`) one set under `data/<name>`, once: the render is
/// stamped with its flags, and preparation resumes by itself.
fn make_set(bin: &Path, data: &Path, set: &DataSet) -> Result<()> {
    let void = data.join(set.name).join("void");
    let prepared = data.join(set.name).join("prepared");
    eprintln!("    {} set ({}, {} sequences of {} frames): {}", set.name, set.size, set.sequences, set.frames, set.what);
    let (sequences, frames, offset) = (set.sequences.to_string(), set.frames.to_string(), set.offset.to_string());
    let synth: Vec<String> = [
        "synth-void",
        "--out",
        &void.display().to_string(),
        "--sequences",
        &sequences,
        "--frames",
        &frames,
        "--size",
        set.size,
        "--seed",
        "0",
        "--density",
        "150",
        "--noise",
        "0.01",
    ]
    .map(String::from)
    .to_vec();
    let wanted = serde_json::to_string(&synth)?;
    crate::ablation::stamped(&void.join(".gpu-check-synth.json"), &wanted, &format!("{} is rendered", void.display()), || {
        structmdc(bin, synth.iter().map(String::as_str).chain(["--force"]))
    })?;
    let (void_arg, prepared_arg) = (void.display().to_string(), prepared.display().to_string());
    structmdc(bin, ["prepare-void", "--root", &void_arg, "--density", "150", "--out", &prepared_arg, "--offset", &offset])
}

/// The CUDA binary itself, on this machine's CPU.
fn structmdc<'a>(bin: &Path, args: impl IntoIterator<Item = &'a str>) -> Result<()> {
    let args: Vec<&str> = args.into_iter().collect();
    let status = Command::new(bin).args(&args).status().with_context(|| format!("running {}", bin.display()))?;
    if !status.success() {
        bail!("structmdc {} failed ({status})", args.first().copied().unwrap_or(""));
    }
    Ok(())
}

/// The binary without symbols (`strip`; a plain copy where there is none).
fn copy_stripped(bin: &Path, dst: &Path) -> Result<()> {
    let stripped = Command::new("strip").arg("--strip-all").arg("-o").arg(dst).arg(bin).status().is_ok_and(|s| s.success());
    if !stripped {
        eprintln!("    no strip here: the binary is carried with its symbols");
        fs::copy(bin, dst).with_context(|| format!("copying {}", bin.display()))?;
    }
    set_executable(dst)
}

fn write_exec(path: &Path, text: &str) -> Result<()> {
    fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    set_executable(path)
}

fn set_executable(path: &Path) -> Result<()> {
    use std::os::unix::fs::PermissionsExt;
    fs::set_permissions(path, fs::Permissions::from_mode(0o755)).with_context(|| format!("chmod {}", path.display()))
}

/// Copies the files under `src` (following hard links: the prepared sets link their images to the
/// rendered ones) into `dst`.
fn copy_dir(src: &Path, dst: &Path) -> Result<()> {
    fs::create_dir_all(dst).with_context(|| format!("creating {}", dst.display()))?;
    for entry in fs::read_dir(src).with_context(|| format!("reading {}", src.display()))? {
        let entry = entry?;
        let (from, to) = (entry.path(), dst.join(entry.file_name()));
        if entry.file_type()?.is_dir() {
            copy_dir(&from, &to)?;
        } else {
            fs::copy(&from, &to).with_context(|| format!("copying {}", from.display()))?;
        }
    }
    Ok(())
}

/// The two training configurations, derived from the repository's so that they match the binary:
/// `small.json` (configs/synth-tiny.json, 5 steps, validation at the start and the end) and
/// `paper.json` (configs/void.json: the paper's networks, batch 4, 448x608 crops; a fixed step count
/// for a throughput measurement, validation only at the end).
fn write_configs(root: &Path, dst: &Path) -> Result<()> {
    fs::create_dir_all(dst)?;
    let read = |name: &str| -> Result<Value> {
        let p = root.join("configs").join(name);
        serde_json::from_str(&fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?)
            .with_context(|| format!("{}: not JSON", p.display()))
    };
    let mut small = read("synth-tiny.json")?;
    let o = small.as_object_mut().context("configs/synth-tiny.json: not an object")?;
    for (k, v) in [
        ("data", json!("data/small")),
        ("out", json!("results/train-small")),
        ("steps", json!(5)),
        ("validate_every", json!(5)),
        ("validate_at_start", json!(true)),
        ("val_max_frames", json!(8)),
        ("checkpoint_every", json!(5)),
        ("device", json!("cuda")),
        ("progress", json!(false)),
    ] {
        o.insert(k.into(), v);
    }
    let mut paper = read("void.json")?;
    let o = paper.as_object_mut().context("configs/void.json: not an object")?;
    o.remove("epochs");
    for (k, v) in [
        ("data", json!("data/paper")),
        ("out", json!("results/train-paper")),
        ("steps", json!(40)),
        ("schedule_unit", json!("steps")),
        ("lr_schedule", json!([[0, 0.0001]])),
        ("validate_every", json!(0)),
        ("validate_at_start", json!(false)),
        ("val_max_frames", json!(2)),
        ("checkpoint_every", json!(0)),
        ("device", json!("cuda")),
        ("progress", json!(false)),
    ] {
        o.insert(k.into(), v);
    }
    for (name, v) in [("small.json", small), ("paper.json", paper)] {
        fs::write(dst.join(name), serde_json::to_string_pretty(&v)? + "\n")?;
    }
    Ok(())
}

/// What the bundle was made from: the commit, the libtorch the binary was built against, the sets.
fn manifest(root: &Path, bin: &Path) -> Result<Value> {
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .current_dir(root)
            .output()
            .ok()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default()
    };
    let dirty = !git(&["status", "--porcelain", "--untracked-files=no"]).is_empty();
    Ok(json!({
        "commit": git(&["rev-parse", "HEAD"]),
        "working_tree_modified": dirty,
        "libtorch": fs::read_to_string(setup::cuda_dir().join("build-version")).unwrap_or_default().trim(),
        "binary_bytes_unstripped": fs::metadata(bin).map(|m| m.len()).unwrap_or(0),
        "sets": SETS.iter().map(|s| json!({"name": s.name, "size": s.size, "sequences": s.sequences, "frames": s.frames, "offset": s.offset, "for": s.what})).collect::<Vec<_>>(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// run.sh's contract with this module: the exit status for "no CUDA device", the devices line it
    /// parses (crates/cli/src/devices.rs prints it), and the files it expects in the bundle.
    #[test]
    fn run_sh_matches_the_bundle() {
        assert!(RUN_SH.contains(&format!("EXIT_NO_DEVICE={EXIT_NO_DEVICE}")));
        assert!(RUN_SH.contains("cuda: available in this build, "));
        for f in ["configs/small.json", "configs/paper.json", "data/small", "data/paper", "fixtures/official-small", "report.py"] {
            assert!(RUN_SH.contains(f), "run.sh does not use {f}");
        }
        for set in SETS {
            assert!(RUN_SH.contains(&format!("data/{}", set.name)), "{}", set.name);
        }
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("xtask-gpu-check-{name}-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// run.sh is valid bash (it is only run on a GPU machine, or by `gpu-check --rehearse`).
    #[test]
    fn run_sh_is_valid_bash() {
        let dir = scratch("bash");
        fs::write(dir.join("run.sh"), RUN_SH).unwrap();
        let o = Command::new("bash").arg("-n").arg(dir.join("run.sh")).output().expect("bash");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        fs::remove_dir_all(&dir).ok();
    }

    /// report.py's readers against known answers: an array against itself and against another, and the
    /// rate of a log whose step times are known. (Python 3 is needed by setup anyway.)
    #[test]
    fn report_py_compares_arrays_and_reads_rates() {
        let dir = scratch("report");
        fs::write(dir.join("report.py"), REPORT_PY).unwrap();
        let py = |args: &[&str]| {
            let o = Command::new("python3").arg(dir.join("report.py")).args(args).output().expect("python3");
            assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
            String::from_utf8_lossy(&o.stdout).trim().to_string()
        };
        let fx = setup::project_root().join("fixtures").join("official-small");
        let (a, b) = (fx.join("kbnet_output_depth.npy"), fx.join("structmdc_output_depth.npy"));
        let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
        assert_eq!(py(&["npy-diff", a, a]), "0.000e+00");
        assert!(py(&["npy-diff", a, b]).parse::<f64>().unwrap() > 1e-3, "the two networks' outputs differ");
        // Steps after the first take 0.25 s each: 4 steps/s; the first (warm-up, 10 s) is skipped.
        let step = |s: f64| {
            format!("{{\"step\": 1, \"time\": {{\"loading_s\": 0.05, \"forward_s\": {s}, \"backward_s\": 0.1, \"optimizer_s\": 0.0}}}}\n")
        };
        let log = dir.join("train_log.jsonl");
        fs::write(&log, [step(9.85), step(0.1), step(0.1), step(0.1)].concat()).unwrap();
        assert_eq!(py(&["train-rate", log.to_str().unwrap(), "1"]), "4.000");
        // 30 epochs of ceil(47000 / 4) steps at 4 steps/s.
        assert_eq!(py(&["schedule", "4"]), format!("{:.1}", 30.0 * 11750.0 / 4.0 / 3600.0));
        fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_configurations_derive_from_the_repository() {
        let dir = scratch("configs");
        write_configs(&setup::project_root(), &dir).unwrap();
        let paper: Value = serde_json::from_str(&fs::read_to_string(dir.join("paper.json")).unwrap()).unwrap();
        assert_eq!(paper["crop"], json!([448, 608]));
        assert_eq!(paper["batch_size"], json!(4));
        assert_eq!(paper["model_size"], json!("paper"));
        assert!(paper.get("epochs").is_none());
        let small: Value = serde_json::from_str(&fs::read_to_string(dir.join("small.json")).unwrap()).unwrap();
        assert_eq!((small["steps"].clone(), small["device"].clone()), (json!(5), json!("cuda")));
        fs::remove_dir_all(&dir).ok();
    }
}
