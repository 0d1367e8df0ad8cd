//! glibc's allocator tuned for libtorch's tensors (Linux, glibc).
//!
//! libtorch allocates every tensor with `posix_memalign`. glibc serves blocks above its mmap
//! threshold (at most 32 MiB) with fresh mappings and unmaps them when they are freed, so each of
//! a training step's hundreds of large activations is paid again in page faults: the kernel zeroes
//! and maps every 4 KiB page on first touch. On two cores a paper-size step spent about 40% of its
//! time in the kernel. Three tunables (read when a process starts) change that:
//!
//! - `glibc.malloc.mmap_max=0`: every block comes from the heap, and a freed block is reused by the
//!   next tensor without a fault or zeroing;
//! - `glibc.malloc.trim_threshold` at 64 GiB: the heap is not given back to the kernel between
//!   steps (the process keeps its peak, which it reaches again every step anyway);
//! - `glibc.malloc.hugetlb=1`: the heap is advised for transparent huge pages (2 MiB, where the
//!   kernel's THP mode is `madvise` or `always`), 512 times fewer faults while it grows.
//!
//! Measured on the depth network's forward and backward at 448x608, batch 4, two cores
//! (docs/performance.md). So the binary starts itself again once with them added to
//! `GLIBC_TUNABLES`. `STRUCTMDC_MALLOC_TUNING=0` keeps glibc's defaults; a `GLIBC_TUNABLES` that
//! already sets any `glibc.malloc` tunable is left as the user set it.

/// The tunables added to `GLIBC_TUNABLES`.
pub const TUNABLES: &str = "glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=68719476736:glibc.malloc.hugetlb=1";

/// Set in the re-executed process, so that it never starts itself again.
const REEXEC_MARK: &str = "STRUCTMDC_MALLOC_TUNED";

/// Re-executes this binary with [`TUNABLES`] added to `GLIBC_TUNABLES`, unless it runs with them
/// already, they are turned off, or this is not glibc on Linux. Returns only when it does not (or
/// the exec failed: the process then goes on with glibc's defaults). Call first, before any thread
/// starts.
pub fn tune() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        use std::os::unix::process::CommandExt;
        let tunables = std::env::var("GLIBC_TUNABLES").unwrap_or_default();
        let off = std::env::var("STRUCTMDC_MALLOC_TUNING").is_ok_and(|v| v == "0");
        if off || tunables.contains("glibc.malloc.") || std::env::var_os(REEXEC_MARK).is_some() {
            return;
        }
        let Ok(exe) = std::env::current_exe() else { return };
        let value = if tunables.is_empty() { TUNABLES.to_string() } else { format!("{tunables}:{TUNABLES}") };
        // `exec` returns only on failure; the process then goes on as started.
        let _failed =
            std::process::Command::new(exe).args(std::env::args_os().skip(1)).env("GLIBC_TUNABLES", value).env(REEXEC_MARK, "1").exec();
    }
}
