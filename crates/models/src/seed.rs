//! libtorch's one process-wide random generator, seeded and drawn under one lock.
//!
//! Weight initialisation (`nn::Init::Randn`) and `Tensor::rand` draw from libtorch's default
//! generator, which every thread of the process shares. Two threads that each call
//! `tch::manual_seed(s)` and then draw (two training runs in one process, or the tests of one test
//! binary, which run on parallel threads) interleave their draws, so a run's starting weights
//! would depend on what its neighbours drew. [`seed_generator`] seeds the generator and returns a
//! guard: draws made while it is held are a pure function of the seed, provided every seeded
//! draw of the process goes through it (`run_training` and the tests do).
//!
//! Starting weights are drawn on the CPU whatever the device a network runs on ([`init_on_cpu`]):
//! libtorch's CUDA generator is another stream of numbers than its CPU one, so variables created
//! on a GPU under the same seed would start from other weights than a CPU run's.

use std::sync::{Mutex, MutexGuard};

use tch::nn::VarStore;
use tch::Device;

static GENERATOR: Mutex<()> = Mutex::new(());

/// Holds libtorch's default generator for the caller; drop it when the seeded draws are done.
#[derive(Debug)]
#[must_use = "the draws are reproducible only while the guard is held"]
pub struct SeededGenerator {
    _guard: MutexGuard<'static, ()>,
}

/// Waits for the generator, seeds it with `seed` (`tch::manual_seed`) and hands it to the caller
/// until the returned guard is dropped. Not re-entrant: do not call it again while holding a guard.
pub fn seed_generator(seed: i64) -> SeededGenerator {
    // A panic while another holder drew leaves nothing half-done in a generator we reseed anyway.
    let guard = GENERATOR.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    tch::manual_seed(seed);
    SeededGenerator { _guard: guard }
}

/// `N` variable stores whose variables `build` creates (drawing their starting weights) on the
/// CPU, under libtorch's generator seeded with `seed` ([`seed_generator`]), then moved to
/// `device` (`VarStore::set_device`): a run on a GPU starts from the weights a CPU run with the
/// same seed starts from, bit for bit. The modules `build` returns keep working after the move:
/// they hold the stores' variables themselves, whose data `set_device` replaces in place.
pub fn init_on_cpu<const N: usize, T>(seed: i64, device: Device, build: impl FnOnce(&[VarStore; N]) -> T) -> ([VarStore; N], T) {
    let mut stores: [VarStore; N] = std::array::from_fn(|_| VarStore::new(Device::Cpu));
    let built = {
        let _seeded = seed_generator(seed);
        build(&stores)
    };
    for store in &mut stores {
        store.set_device(device);
    }
    (stores, built)
}
