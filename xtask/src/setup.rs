//! `cargo xtask setup`: provision libtorch 2.11.0 (CPU) for `tch = "=0.24.0"` from PyPI wheels.
//!
//! Why wheels: the CPU-only libtorch archives live on a host these machines cannot reach, Debian's
//! `libtorch-dev` is 1.13 (too old), and tch's `download-libtorch` feature needs that host too. PyPI is
//! reachable, and the `torch==2.11.0` wheel carries a complete libtorch (see docs/libtorch.md).
//! We keep only what tch links: headers, `libtorch_cpu.so`, `libc10.so`, `libgomp.so.1`, plus the two CUDA
//! runtime libraries `libtorch_cpu.so` needs even on CPU. With no `libtorch_cuda.so` present, torch-sys links
//! no CUDA library.

use anyhow::{bail, Context, Result};
use sha2::{Digest, Sha256};
use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

pub const TORCH_VERSION: &str = "2.11.0";

/// A wheel we download, with the sha256 we expect (pinned; a mismatch aborts the setup).
struct Wheel {
    requirement: &'static str,
    file: &'static str,
    sha256: &'static str,
}

const WHEELS: &[Wheel] = &[
    Wheel {
        requirement: "torch==2.11.0",
        file: "torch-2.11.0-cp311-cp311-manylinux_2_28_x86_64.whl",
        sha256: "7aa2f9bbc6d4595ba72138026b2074be1233186150e9292865e04b7a63b8c67a",
    },
    Wheel {
        requirement: "nvidia-cuda-runtime==13.0.96",
        file: "nvidia_cuda_runtime-13.0.96-py3-none-manylinux2014_x86_64.manylinux_2_17_x86_64.whl",
        sha256: "7f82250d7782aa23b6cfe765ecc7db554bd3c2870c43f3d1821f1d18aebf0548",
    },
    Wheel {
        requirement: "nvidia-cuda-cupti==13.0.85",
        file: "nvidia_cuda_cupti-13.0.85-py3-none-manylinux_2_25_x86_64.whl",
        sha256: "4eb01c08e859bf924d222250d2e8f8b8ff6d3db4721288cf35d14252a4d933c8",
    },
];

/// Where libtorch lives and whether this project manages it.
pub struct Libtorch {
    pub dir: PathBuf,
    /// `false` when the user pointed `LIBTORCH` at their own installation.
    pub managed: bool,
}

pub fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask lives in the workspace").to_path_buf()
}

pub fn managed_dir() -> PathBuf {
    project_root().join("target").join("libtorch")
}

/// The libtorch in use: `.cargo/config.toml` sets `LIBTORCH` to `target/libtorch` for every process cargo
/// starts (this one included); a `LIBTORCH` exported by the user overrides it.
pub fn locate() -> Libtorch {
    let managed = managed_dir();
    match std::env::var_os("LIBTORCH").map(PathBuf::from) {
        Some(dir) if !same_path(&dir, &managed) => Libtorch { dir, managed: false },
        _ => Libtorch { dir: managed, managed: true },
    }
}

fn same_path(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

fn installed_version(dir: &Path) -> Option<String> {
    fs::read_to_string(dir.join("build-version")).ok().map(|s| s.trim().to_string())
}

fn is_complete(dir: &Path) -> bool {
    installed_version(dir).as_deref() == Some(TORCH_VERSION)
        && ["libtorch_cpu.so", "libc10.so", "libtorch.so", "libcudart.so.13", "libcupti.so.13"]
            .iter()
            .all(|f| dir.join("lib").join(f).exists())
        && dir.join("include").join("torch").is_dir()
}

pub fn run() -> Result<Libtorch> {
    let lt = locate();
    if !lt.managed {
        let v = installed_version(&lt.dir);
        if v.as_deref().map(|v| v.starts_with(TORCH_VERSION)) != Some(true) {
            bail!(
                "LIBTORCH={} holds libtorch {:?}, but tch 0.24 needs {TORCH_VERSION}: unset LIBTORCH to let \
                 `cargo xtask setup` provision one under target/libtorch",
                lt.dir.display(),
                v.unwrap_or_else(|| "(no build-version file)".into())
            );
        }
        eprintln!("setup: using your libtorch {} at {} (LIBTORCH)", TORCH_VERSION, lt.dir.display());
        return Ok(lt);
    }
    if is_complete(&lt.dir) {
        eprintln!("setup: libtorch {TORCH_VERSION} already at {}: nothing to do", lt.dir.display());
        return Ok(lt);
    }
    let t0 = Instant::now();
    eprintln!("setup: provisioning libtorch {TORCH_VERSION} (CPU) into {} from PyPI wheels", lt.dir.display());
    let target = project_root().join("target");
    let wheels = target.join("libtorch-wheels");
    fs::create_dir_all(&wheels).with_context(|| format!("creating {}", wheels.display()))?;
    download(&wheels)?;
    for w in WHEELS {
        let path = wheels.join(w.file);
        let got = sha256_file(&path)?;
        if got != w.sha256 {
            bail!("{}: sha256 {got} does not match the pinned {}; delete it and rerun", path.display(), w.sha256);
        }
        eprintln!("setup: sha256 ok   {}", w.file);
    }
    let staging = target.join("libtorch.partial");
    if staging.exists() {
        fs::remove_dir_all(&staging).with_context(|| format!("removing {}", staging.display()))?;
    }
    extract(&wheels, &staging)?;
    fs::write(staging.join("build-version"), format!("{TORCH_VERSION}\n"))?;
    if !is_complete(&staging) {
        bail!("{}: extraction left an incomplete libtorch", staging.display());
    }
    if lt.dir.exists() {
        fs::remove_dir_all(&lt.dir).with_context(|| format!("removing the incomplete {}", lt.dir.display()))?;
    }
    fs::rename(&staging, &lt.dir).with_context(|| format!("moving libtorch into {}", lt.dir.display()))?;
    fs::remove_dir_all(&wheels).ok();
    eprintln!("setup: libtorch {TORCH_VERSION} ready at {} ({:.1} s)", lt.dir.display(), t0.elapsed().as_secs_f64());
    Ok(lt)
}

fn python() -> &'static str {
    if Command::new("python3").arg("--version").output().is_ok() {
        "python3"
    } else {
        "python"
    }
}

fn download(dest: &Path) -> Result<()> {
    let missing: Vec<&Wheel> = WHEELS.iter().filter(|w| sha256_file(&dest.join(w.file)).map(|s| s != w.sha256).unwrap_or(true)).collect();
    if missing.is_empty() {
        eprintln!("setup: wheels already downloaded in {}", dest.display());
        return Ok(());
    }
    eprintln!(
        "setup: downloading {} with pip (about 540 MB; only PyPI is needed)",
        missing.iter().map(|w| w.requirement).collect::<Vec<_>>().join(", ")
    );
    let mut cmd = Command::new(python());
    cmd.args(["-m", "pip", "download", "--no-deps", "--only-binary=:all:", "--python-version", "3.11"]);
    // pip matches platform tags exactly; the cupti wheel is tagged 2_25, the runtime 2014.
    for tag in ["manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_25_x86_64", "manylinux2014_x86_64"] {
        cmd.args(["--platform", tag]);
    }
    cmd.arg("-d").arg(dest);
    cmd.args(missing.iter().map(|w| w.requirement));
    let status = cmd.status().context("running `python3 -m pip download` (is Python 3 with pip installed?)")?;
    if !status.success() {
        bail!("pip download failed ({status}); it needs access to PyPI");
    }
    Ok(())
}

fn sha256_file(path: &Path) -> Result<String> {
    let mut f = fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Unpacks the parts tch needs with Python's zipfile (Python is already required for pip, and this keeps
/// a zip implementation out of xtask's build).
fn extract(wheels: &Path, out: &Path) -> Result<()> {
    eprintln!("setup: extracting headers and CPU libraries into {}", out.display());
    const SCRIPT: &str = r#"
import os, shutil, sys, zipfile
wheels, out = sys.argv[1], sys.argv[2]
lib = os.path.join(out, "lib"); os.makedirs(lib, exist_ok=True)
keep = {"libtorch_cpu.so", "libc10.so", "libgomp.so.1", "libcudart.so.13", "libcupti.so.13"}
for name in sorted(os.listdir(wheels)):
    if not name.endswith(".whl"): continue
    with zipfile.ZipFile(os.path.join(wheels, name)) as z:
        for info in z.infolist():
            n = info.filename
            if n.endswith("/"): continue
            if n.startswith("torch/include/") or n.startswith("torch/share/"):
                dst = os.path.join(out, n[len("torch/"):])
            elif os.path.basename(n) in keep and "/lib/" in "/" + n:
                dst = os.path.join(lib, os.path.basename(n))
            else:
                continue
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            with z.open(info) as s, open(dst, "wb") as d: shutil.copyfileobj(s, d)
os.symlink("libtorch_cpu.so", os.path.join(lib, "libtorch.so"))
"#;
    let status = Command::new(python()).arg("-c").arg(SCRIPT).arg(wheels).arg(out).status()?;
    if !status.success() {
        bail!("extracting the wheels failed ({status})");
    }
    Ok(())
}
