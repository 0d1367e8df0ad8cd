//! Where the host waits for the device: reads of tensor values into host memory, and the
//! synchronisation a timer needs.
//!
//! On a GPU, every value read back to the host (`double_value`, `int64_value`, `Vec::try_from`)
//! waits for all the work queued before it and leaves the GPU idle until the host queues more, so
//! the training step reads once, at its end. Every such read of the training step goes through
//! [`read`], which counts it in a process-wide counter ([`reads`]): libtorch has no hook for
//! device-to-host copies, so the counter is what `crates/train/tests/host_reads.rs` holds the
//! loop to.

use std::sync::atomic::{AtomicU64, Ordering};

use tch::{kind::Element, Device, Kind, TchError, Tensor};

static READS: AtomicU64 = AtomicU64::new(0);

/// Host reads made through [`read`] (and [`read_scalars`]) by this process so far.
pub fn reads() -> u64 {
    READS.load(Ordering::Relaxed)
}

/// The values of `t`, flattened in row-major order, in host memory: one device-to-host read,
/// counted. `T` must match `t`'s kind (convert first: `to_kind` runs on the device).
pub fn read<T: Element + Copy>(t: &Tensor) -> Result<Vec<T>, TchError> {
    READS.fetch_add(1, Ordering::Relaxed);
    Vec::<T>::try_from(t.detach().to_device(Device::Cpu).flatten(0, -1))
}

/// `N` scalars (0-d or one-element tensors, of any kinds, on one device) in one read: they are
/// stacked as float64 on their device, then read once. Float64 holds every float32 value and every
/// count below 2^53 exactly, so each value is what its own `double_value` would give. A tensor of
/// more than one element is an error.
pub fn read_scalars<const N: usize>(values: [&Tensor; N]) -> Result<[f64; N], TchError> {
    if N == 0 {
        return Ok([0.0; N]);
    }
    let column = values.iter().map(|v| v.detach().to_kind(Kind::Double).f_reshape([1])).collect::<Result<Vec<_>, _>>()?;
    let read = read::<f64>(&Tensor::f_cat(&column, 0)?)?;
    read.try_into().map_err(|v: Vec<f64>| TchError::Shape(format!("read {} values of {N} scalars", v.len())))
}

/// Waits until the device has done all the work queued on it, so that a host timer read next
/// measures that work and not only its launch (CUDA runs kernels asynchronously). On the CPU,
/// where every operation is done when it returns, nothing.
pub fn synchronize(device: Device) {
    if let Device::Cuda(index) = device {
        tch::Cuda::synchronize(index as i64);
    }
}
