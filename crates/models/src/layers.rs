//! Building blocks shared by the networks: bias-free Xavier-normal convolutions with an activation,
//! min-pooling that ignores zeros, resizing.

use tch::nn::{self, Module};
use tch::Tensor;

/// The non-linearity after a convolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Activation {
    /// LeakyReLU with this negative slope (0.2 in KBNet and MDR). Written as max(x, slope x):
    /// tch's `leaky_relu` has libtorch's fixed 0.01 slope.
    Leaky(f64),
    Tanh,
    /// Linear output.
    Identity,
}

impl Activation {
    pub(crate) fn apply(self, x: &Tensor) -> Tensor {
        match self {
            Activation::Leaky(slope) => x.maximum(&(x * slope)),
            Activation::Tanh => x.tanh(),
            Activation::Identity => x.shallow_clone(),
        }
    }
}

/// Standard deviation of Xavier (Glorot) normal initialisation of a conv weight [out, in, k, k]:
/// gain 1, sqrt(2 / (fan_in + fan_out)) with fan_in = in k^2 and fan_out = out k^2 (as PyTorch's
/// `xavier_normal_`, which KBNet and Struct-MDC use).
pub(crate) fn xavier_normal_std(c_in: i64, c_out: i64, k: i64) -> f64 {
    (2.0 / ((c_in + c_out) * k * k) as f64).sqrt()
}

/// A bias-free 2D convolution (same padding k/2) followed by an activation.
#[derive(Debug)]
pub(crate) struct Conv {
    conv: nn::Conv2D,
    act: Activation,
}

impl Conv {
    /// Weights at `path/weight`, Xavier-normal.
    pub(crate) fn new(path: &nn::Path, c_in: i64, c_out: i64, k: i64, stride: i64, act: Activation) -> Self {
        let cfg = nn::ConvConfig {
            stride,
            padding: k / 2,
            bias: false,
            ws_init: nn::Init::Randn { mean: 0.0, stdev: xavier_normal_std(c_in, c_out, k) },
            ..Default::default()
        };
        Conv { conv: nn::conv2d(path, c_in, c_out, k, cfg), act }
    }

    /// The convolution without its activation (the pose net inserts batch norm in between).
    pub(crate) fn linear(&self, x: &Tensor) -> Tensor {
        self.conv.forward(x)
    }

    pub(crate) fn forward(&self, x: &Tensor) -> Tensor {
        self.act.apply(&self.conv.forward(x))
    }
}

/// Marker for "no valid value" in min-pooling; any real depth or feature magnitude is far below it.
const NO_VALUE: f64 = 1e30;

/// Min-pooling that ignores zeros: zeros (no depth / no activation) are replaced by a huge value, the
/// minimum is taken as -maxpool(-x), and windows with nothing non-zero are restored to 0. This is
/// KBNet's and Struct-MDC's trick (they use 999 as the flag; 1e30 cannot collide with a real value).
pub(crate) fn min_pool_ignoring_zeros(x: &Tensor, k: i64, stride: i64, padding: i64) -> Tensor {
    let filled = x.masked_fill(&x.eq(0.0), NO_VALUE);
    let pooled = -((-filled).max_pool2d([k, k], [stride, stride], [padding, padding], [1, 1], false));
    pooled.masked_fill(&pooled.ge(NO_VALUE * 0.5), 0.0)
}

/// Max-pooling with the same arguments (padding pads with -inf, so it never wins).
pub(crate) fn max_pool(x: &Tensor, k: i64, stride: i64, padding: i64) -> Tensor {
    x.max_pool2d([k, k], [stride, stride], [padding, padding], [1, 1], false)
}

/// (height, width) of an NCHW tensor.
pub(crate) fn hw(x: &Tensor) -> (i64, i64) {
    let s = x.size();
    (s[s.len() - 2], s[s.len() - 1])
}

/// Nearest-neighbour resize to an exact size (so skips of odd sizes line up).
pub(crate) fn upsample_nearest(x: &Tensor, size: (i64, i64)) -> Tensor {
    x.upsample_nearest2d([size.0, size.1], None, None)
}

/// Bilinear resize, align_corners = false (PyTorch's `interpolate` default, used by the MDR reference).
pub(crate) fn upsample_bilinear(x: &Tensor, size: (i64, i64)) -> Tensor {
    x.upsample_bilinear2d([size.0, size.1], false, None, None)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn min_pool_ignores_zeros_but_keeps_negative_values() {
        // 2x2/2 windows: {0, 3, 0, 0} -> 3; {-1, 2, 0, 0} -> -1; {0, 0, 0, 0} -> 0.
        // Row-major 2x6: windows are columns (0,1), (2,3), (4,5).
        let x = Tensor::from_slice(&[0.0f32, 3.0, -1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).view([1, 1, 2, 6]);
        let m = min_pool_ignoring_zeros(&x, 2, 2, 0);
        let got: Vec<f32> = Vec::try_from(m.flatten(0, -1)).unwrap();
        assert_eq!(got, vec![3.0, -1.0, 0.0]);
        // Gradient flows to the selected element only.
        let xs = Tensor::from_slice(&[0.0f32, 3.0, 5.0, 0.0]).view([1, 1, 2, 2]).set_requires_grad(true);
        min_pool_ignoring_zeros(&xs, 2, 2, 0).sum(Kind::Float).backward();
        let g: Vec<f32> = Vec::try_from(xs.grad().flatten(0, -1)).unwrap();
        assert_eq!(g, vec![0.0, 1.0, 0.0, 0.0]);
    }

    #[test]
    fn leaky_relu_has_the_configured_slope() {
        let x = Tensor::from_slice(&[-2.0f32, 0.0, 3.0]);
        let y: Vec<f32> = Vec::try_from(Activation::Leaky(0.2).apply(&x)).unwrap();
        assert_eq!(y, vec![-0.4, 0.0, 3.0]);
    }

    #[test]
    fn xavier_std_matches_pytorch() {
        // xavier_normal_ on Conv2d(16, 32, 3): sqrt(2 / (16*9 + 32*9)).
        assert!((xavier_normal_std(16, 32, 3) - (2.0f64 / 432.0).sqrt()).abs() < 1e-15);
        let vs = tch::nn::VarStore::new(Device::Cpu);
        let conv = Conv::new(&vs.root(), 64, 64, 3, 1, Activation::Identity);
        let std = conv.conv.ws.std(true).double_value(&[]);
        let want = xavier_normal_std(64, 64, 3);
        assert!((std - want).abs() < 0.05 * want, "std {std} want {want}");
        assert!(conv.conv.bs.is_none());
    }
}
