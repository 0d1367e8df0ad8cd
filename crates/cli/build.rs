//! Build script of the `structmdc` binary: which libtorch it is built against, and, where that libtorch
//! has CUDA, the link flag that makes the binary load the CUDA backend.
//!
//! Why a link flag: torch-sys asks for `-ltorch_cuda` whenever `$LIBTORCH/lib/libtorch_cuda.so` exists,
//! but rustc links with `--as-needed`, and since no symbol of `libtorch_cuda.so` is referenced (its CUDA
//! kernels register themselves from static initialisers) the linker drops it: `Cuda::is_available()` is
//! then false on a machine with a GPU (tch-rs issue 980; tch's own `--no-as-needed` reaches only tch's
//! targets). `--no-as-needed` around `-ltorch_cuda` for our binary keeps it as a `NEEDED` entry, so the
//! loader maps it at start, before the first torch call, and a missing CUDA library fails at start with
//! the loader's message (and shows in `ldd`) instead of the binary silently running on the CPU. The
//! alternative, `dlopen("libtorch_cuda.so")` before the first torch call, would need unsafe code in
//! `main`, a search path of its own, and would hide the dependency from `ldd`. A CPU libtorch (no
//! `libtorch_cuda.so`) gets no flag at all, so the default build is unchanged.
//!
//! `STRUCTMDC_LIBTORCH_BUILD_VERSION` is `$LIBTORCH/build-version` (tch has no libtorch version call;
//! torch-sys checks the same file). `structmdc devices` prints both.

use std::path::PathBuf;

fn main() {
    // The same variables torch-sys reads to find libtorch (`LIBTORCH_LIB` overrides where lib/ is).
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-env-changed=LIBTORCH_LIB");
    let libtorch = std::env::var_os("LIBTORCH").map(PathBuf::from);
    let lib = std::env::var_os("LIBTORCH_LIB").map(PathBuf::from).or_else(|| libtorch.clone()).map(|d| d.join("lib"));

    let version = libtorch.as_ref().map(|d| d.join("build-version")).filter(|f| f.is_file()).and_then(|f| {
        // Existing paths only: a missing one would make cargo rerun this script on every build.
        println!("cargo:rerun-if-changed={}", f.display());
        std::fs::read_to_string(&f).ok().map(|s| s.trim().to_string())
    });
    println!("cargo:rustc-env=STRUCTMDC_LIBTORCH_BUILD_VERSION={}", version.as_deref().unwrap_or("unknown"));

    let cuda = lib.as_ref().is_some_and(|l| l.join("libtorch_cuda.so").is_file());
    if let Some(lib) = lib.as_ref().filter(|l| l.is_dir()) {
        // A libtorch swapped in place (setup reprovisioning it) relinks.
        println!("cargo:rerun-if-changed={}", lib.display());
    }
    if cuda {
        println!("cargo:rustc-link-arg-bins=-Wl,--push-state,--no-as-needed,-ltorch_cuda,--pop-state");
    }
    println!("cargo:rustc-env=STRUCTMDC_LIBTORCH_CUDA_LINKED={}", if cuda { "yes" } else { "no" });
}
