//! Multiply-adds counted as the convolutions run: the work of a forward pass, for `bench models`'
//! and `bench train`'s achieved GFLOP/s (2 flops a multiply-add). Counted per thread, so a count
//! sees only the forward it wraps; the counting costs a few shape reads per convolution.

use std::cell::Cell;

use tch::Tensor;

thread_local! {
    static COUNT: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Runs `f` and returns its result with the multiply-adds of the convolutions it ran on this
/// thread (nested counts are not supported: the inner one takes over the counter).
pub fn count_macs<R>(f: impl FnOnce() -> R) -> (R, u64) {
    COUNT.with(|c| c.set(Some(0)));
    let r = f();
    let n = COUNT.with(|c| c.take()).unwrap_or(0);
    (r, n)
}

/// The multiply-adds counted so far by the enclosing [`count_macs`] (0 outside one).
pub fn macs_so_far() -> u64 {
    COUNT.with(|c| c.get()).unwrap_or(0)
}

/// Adds a convolution's multiply-adds (one group): every output element reads `c_in * kh * kw`
/// inputs of `weight` `[c_out, c_in, kh, kw]`.
pub(crate) fn record_conv(output: &Tensor, weight: &Tensor) {
    COUNT.with(|c| {
        if let Some(n) = c.get() {
            let w = weight.size();
            let per_output: i64 = w[1..].iter().product();
            c.set(Some(n + (output.numel() as u64) * per_output as u64));
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layers::{Activation, Conv};
    use tch::{nn, Device, Kind};

    #[test]
    fn a_convolution_counts_its_outputs_times_its_kernel() {
        let vs = nn::VarStore::new(Device::Cpu);
        let conv = Conv::new(&(vs.root() / "c"), 2, 4, 3, 1, Activation::Identity);
        let strided = Conv::new(&(vs.root() / "s"), 4, 3, 3, 2, Activation::Identity);
        let x = Tensor::ones([1, 2, 5, 6], (Kind::Float, Device::Cpu));
        let (y, n) = count_macs(|| strided.forward(&conv.forward(&x)));
        // 4 x 5 x 6 outputs of 2 x 3 x 3 taps, then 3 x 3 x 3 outputs (stride 2, padding 1) of 4 x 3 x 3.
        assert_eq!(y.size(), [1, 3, 3, 3]);
        assert_eq!(n, 4 * 5 * 6 * 18 + 3 * 3 * 3 * 36);
        // Outside a count nothing is counted, and a count starts at 0.
        let _ = conv.forward(&x);
        assert_eq!(macs_so_far(), 0);
        assert_eq!(count_macs(|| conv.forward(&x)).1, 4 * 5 * 6 * 18);
    }
}
