//! Building blocks shared by the networks: bias-free Xavier-normal convolutions with an activation,
//! min-pooling that ignores zeros, resizing.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// Which implementation of the forward pass runs. Both compute the same function of the same
/// variables: `Reference` is the straightforward transcription of the authors' layers (kept to check
/// the fast path against and to time it); `Fast` (the default) reorganises the work — separable
/// pools, convolutions on only the pixels a strided 1x1 convolution reads, nearest-upsampling
/// convolutions as four 2x2 phase convolutions, fewer concatenations — with outputs equal to
/// `Reference` up to float rounding (tests: `crates/models/tests/fast_path.rs`). Both are
/// differentiable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ForwardPath {
    Reference,
    #[default]
    Fast,
}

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

    /// The same function as [`Self::apply`] in one libtorch op: `leaky_relu_backward(x, x, slope)`
    /// is `x > 0 ? x : slope x`, the LeakyReLU with any slope (tch's `leaky_relu` fixes 0.01), and its
    /// derivative with respect to its first argument is again the LeakyReLU mask (that with respect
    /// to the second is zero), so autograd gives LeakyReLU's gradient.
    pub(crate) fn apply_fast(self, x: &Tensor) -> Tensor {
        match self {
            Activation::Leaky(slope) => x.leaky_relu_backward(x, slope, false),
            other => other.apply(x),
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
    /// The kind of the weights (float32, or float64 after `VarStore::double`).
    pub(crate) fn kind(&self) -> Kind {
        self.conv.ws.kind()
    }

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

    /// Weights at `path/weight`, all zero: an output that starts at 0 and learns from there.
    pub(crate) fn zeroed(path: &nn::Path, c_in: i64, c_out: i64, k: i64, act: Activation) -> Self {
        let cfg = nn::ConvConfig { padding: k / 2, bias: false, ws_init: nn::Init::Const(0.0), ..Default::default() };
        Conv { conv: nn::conv2d(path, c_in, c_out, k, cfg), act }
    }

    /// The convolution without its activation (the pose net inserts batch norm in between).
    pub(crate) fn linear(&self, x: &Tensor) -> Tensor {
        let y = self.conv.forward(x);
        crate::macs::record_conv(&y, &self.conv.ws);
        y
    }

    pub(crate) fn forward(&self, x: &Tensor) -> Tensor {
        self.act.apply(&self.linear(x))
    }

    /// The forward of `path` (the fast path fuses the activation into one op).
    pub(crate) fn forward_path(&self, x: &Tensor, path: ForwardPath) -> Tensor {
        match path {
            ForwardPath::Reference => self.forward(x),
            ForwardPath::Fast => self.act.apply_fast(&self.linear(x)),
        }
    }

    pub(crate) fn weight(&self) -> &Tensor {
        &self.conv.ws
    }

    pub(crate) fn activation(&self) -> Activation {
        self.act
    }

    /// The convolution with stride 1 and no padding, then the activation: for a 1x1 convolution of
    /// stride s, this on `x[.., ::s, ::s]` gives exactly its output (those are the only pixels it reads).
    pub(crate) fn forward_1x1_unstrided(&self, x: &Tensor) -> Tensor {
        let y = x.conv2d(&self.conv.ws, None::<Tensor>, [1, 1], [0, 0], [1, 1], 1);
        crate::macs::record_conv(&y, &self.conv.ws);
        self.act.apply_fast(&y)
    }

    /// Nearest 2x upsampling followed by this 3x3 (stride 1, padding 1) convolution and its
    /// activation, written into channels `0..c_out` of `out` [B, c_out + ..., 2h, 2w], for `x` [B, c_in, h, w].
    ///
    /// Output pixel (2i + a, 2j + b) of the 3x3 convolution of the upsampled map reads input rows
    /// {i-1, i, i} (a = 0) or {i, i, i+1} (a = 1), and likewise columns, so it is a 2x2 convolution of
    /// `x` with the kernel rows (and columns) that read the same input row summed: [w0, w1 + w2] or
    /// [w0 + w1, w2]. The four phases run as one convolution with 4 c_out output channels (2.25x fewer
    /// multiply-adds than the 3x3 at the upsampled size) and are interleaved into `out`. The zero
    /// padding agrees: the upsampled map's row -1 and row 2h are the input's row -1 and row h.
    pub(crate) fn upsample2_conv_into(&self, x: &Tensor, out: &Tensor) {
        let w = &self.conv.ws;
        let ws = w.size();
        assert_eq!((ws[2], ws[3]), (3, 3), "phase convolution needs a 3x3 kernel");
        let c_out = ws[0];
        let taps = |w: &Tensor, dim: i64, a: i64| -> Tensor {
            if a == 0 {
                Tensor::cat(&[w.narrow(dim, 0, 1), w.narrow(dim, 1, 1) + w.narrow(dim, 2, 1)], dim)
            } else {
                Tensor::cat(&[w.narrow(dim, 0, 1) + w.narrow(dim, 1, 1), w.narrow(dim, 2, 1)], dim)
            }
        };
        let mut phases = Vec::with_capacity(4);
        for a in 0..2 {
            let wr = taps(w, 2, a);
            for b in 0..2 {
                phases.push(taps(&wr, 3, b));
            }
        }
        let wp = Tensor::cat(&phases, 0); // [4 c_out, c_in, 2, 2], phases (0,0), (0,1), (1,0), (1,1)
        let (h, wd) = hw(x);
        // Padding 1 with a 2x2 kernel: (h + 1) x (w + 1) outputs; output row p reads input rows p-1, p.
        let y = x.conv2d(&wp, None::<Tensor>, [1, 1], [1, 1], [1, 1], 1);
        crate::macs::record_conv(&y, &wp);
        let y = self.act.apply_fast(&y);
        let os = out.size();
        let dst = out.narrow(1, 0, c_out).view([os[0], c_out, h, 2, wd, 2]);
        for a in 0..2 {
            for b in 0..2 {
                let src = y.narrow(1, (2 * a + b) * c_out, c_out).narrow(2, a, h).narrow(3, b, wd);
                let mut d = dst.select(5, b).select(3, a);
                d.copy_(&src);
            }
        }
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

#[cfg(test)]
/// [`min_pool_ignoring_zeros`] for stride 1 and same padding (k odd), as a row pool followed by a column
/// pool: O(k) a pixel instead of O(k^2), and exactly equal (a max over a rectangle is the max over its
/// rows of the max over its columns, with the -inf padding never winning in either).
pub(crate) fn min_pool_ignoring_zeros_separable(x: &Tensor, k: i64) -> Tensor {
    let neg_filled = negated_zero_flagged(x);
    unflag_min(&max_pool_separable(&neg_filled, k))
}

/// -x with zeros replaced by -[`NO_VALUE`]: a max-pool of it is the negated min-pool ignoring zeros.
pub(crate) fn negated_zero_flagged(x: &Tensor) -> Tensor {
    -x.masked_fill(&x.eq(0.0), NO_VALUE)
}

/// From a max-pool of [`negated_zero_flagged`] back to the min-pool ignoring zeros.
pub(crate) fn unflag_min(pooled_neg: &Tensor) -> Tensor {
    let pooled = -pooled_neg;
    pooled.masked_fill(&pooled.ge(NO_VALUE * 0.5), 0.0)
}

/// Stride-1 same-padding k x k max-pool (k odd) as a 1 x k pool then a k x 1 pool; exactly
/// [`max_pool`]`(x, k, 1, k / 2)`.
pub(crate) fn max_pool_separable(x: &Tensor, k: i64) -> Tensor {
    let p = k / 2;
    x.max_pool2d([1, k], [1, 1], [0, p], [1, 1], false).max_pool2d([k, 1], [1, 1], [p, 0], [1, 1], false)
}

/// [`min_pool_ignoring_zeros`]`(x, 2, 2, 0)` (2x2, stride 2, floor mode), exactly, without the
/// reference's full-size masked fills (its slowest part, and ones that lose the channels-last layout).
///
/// Zeros are flagged with `where` (layout-preserving). Without autograd (`x` does not require grad)
/// the four pixels of each window are then combined with `minimum` on strided views, element-wise
/// and vectorised in any layout (a 2x2 pool of the negation is as fast only where `x` is
/// channels-last; `fmin` after turning zeros into NaN, tried before, calls libm per element), and
/// flagged minima become 0; NaN propagates as in the pool. With autograd the negation is max-pooled,
/// as the reference does, so each window's gradient goes to one pixel as there.
pub(crate) fn min_pool2_ignoring_zeros_fast(x: &Tensor) -> Tensor {
    let flagged = x.where_scalarother(&x.ne(0.0), NO_VALUE);
    if x.requires_grad() {
        return unflag_min(&(-flagged).max_pool2d([2, 2], [2, 2], [0, 0], [1, 1], false));
    }
    let (h, w) = hw(x);
    let v = |a: i64, b: i64| flagged.slice(2, a, 2 * (h / 2), 2).slice(3, b, 2 * (w / 2), 2);
    let m = v(0, 0).minimum(&v(0, 1)).minimum(&v(1, 0).minimum(&v(1, 1)));
    // `not >=` rather than `<`, so a NaN window stays NaN, as `unflag_min` leaves it.
    m.where_scalarother(&m.ge(NO_VALUE * 0.5).logical_not(), 0.0)
}

/// An uninitialised [B, `c`, h, w] buffer of `x`'s batch, kind and device, stored channels-last
/// (NHWC) when `channels_last`: what a concatenation is written into part by part.
pub(crate) fn empty_maps(x: &Tensor, c: i64, (h, w): (i64, i64), channels_last: bool) -> Tensor {
    let (b, opts) = (x.size()[0], (x.kind(), x.device()));
    if channels_last {
        Tensor::empty([b, h, w, c], opts).permute([0, 3, 1, 2])
    } else {
        Tensor::empty([b, c, h, w], opts)
    }
}

/// Copies `parts` into consecutive channels of `buf`, from channel `from` on.
pub(crate) fn copy_into_channels(buf: &Tensor, from: i64, parts: &[&Tensor]) {
    let mut c = from;
    for p in parts {
        let n = p.size()[1];
        buf.narrow(1, c, n).copy_(p);
        c += n;
    }
}

/// `parts` [B, c_i, H, W] concatenated along the channels into one channels-last tensor: each part
/// copied once into its channels of an NHWC buffer, so the concatenation is also the layout change
/// (a convolution of a 1-channel input gives NCHW, and the pools after MDR's first layers are
/// several times faster channels-last).
pub(crate) fn cat_channels_last(parts: &[&Tensor]) -> Tensor {
    let c: i64 = parts.iter().map(|p| p.size()[1]).sum();
    let buf = empty_maps(parts[0], c, hw(parts[0]), true);
    copy_into_channels(&buf, 0, parts);
    buf
}

/// Max-pooling with the same arguments (padding pads with -inf, so it never wins).
pub(crate) fn max_pool(x: &Tensor, k: i64, stride: i64, padding: i64) -> Tensor {
    x.max_pool2d([k, k], [stride, stride], [padding, padding], [1, 1], false)
}

/// The same NCHW tensor with its values stored channels-last (NHWC strides), which oneDNN's
/// convolutions take without reordering; outputs of convolutions, pools, resizes and element-wise ops
/// of channels-last inputs stay channels-last. Values are unchanged.
pub(crate) fn channels_last(x: &Tensor) -> Tensor {
    x.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

/// Whether `x` [B,C,H,W] is stored channels-last (for C > 1).
pub(crate) fn is_channels_last(x: &Tensor) -> bool {
    let (s, st) = (x.size(), x.stride());
    s[1] > 1 && st[1] == 1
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
        // The one-op form: the same values and the same gradient.
        let xs = Tensor::from_slice(&[-2.0f32, -0.5, 0.0, 0.25, 3.0]).set_requires_grad(true);
        let y = Activation::Leaky(0.2).apply_fast(&xs);
        let want = Activation::Leaky(0.2).apply(&xs);
        assert_eq!(Vec::<f32>::try_from(&y).unwrap(), Vec::<f32>::try_from(&want).unwrap());
        (&y * Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0, 5.0])).sum(Kind::Float).backward();
        let g: Vec<f32> = Vec::try_from(xs.grad()).unwrap();
        assert_eq!(g, vec![0.2, 0.4, 0.6, 4.0, 5.0]);
    }

    #[test]
    fn separable_pools_equal_square_pools() {
        let _seeded = crate::seed_generator(3);
        let opts = (Kind::Float, Device::Cpu);
        // Sparse non-negative depth with many empty windows, odd sizes, batch 2, two channels.
        let x = Tensor::rand([2, 2, 37, 53], opts) * Tensor::rand([2, 2, 37, 53], opts).lt(0.02).to_kind(Kind::Float);
        for k in [3, 5, 15, 29] {
            let sq = max_pool(&x, k, 1, k / 2);
            assert!(sq.equal(&max_pool_separable(&x, k)), "max {k}");
            let sq = min_pool_ignoring_zeros(&x, k, 1, k / 2);
            assert!(sq.equal(&min_pool_ignoring_zeros_separable(&x, k)), "min {k}");
        }
        // Signed values too (the min-pool keeps negatives).
        let y = Tensor::randn([1, 3, 20, 31], opts);
        assert!(max_pool(&y, 7, 1, 3).equal(&max_pool_separable(&y, 7)));
        assert!(min_pool_ignoring_zeros(&y, 7, 1, 3).equal(&min_pool_ignoring_zeros_separable(&y, 7)));
    }

    #[test]
    fn fast_2x2_min_pool_equals_the_reference_with_and_without_autograd() {
        let _seeded = crate::seed_generator(5);
        let opts = (Kind::Float, Device::Cpu);
        // Signed values with exact zeros (single ones and whole windows), odd sizes (floor mode).
        let x = Tensor::randn([2, 3, 17, 22], opts) * Tensor::rand([2, 3, 17, 22], opts).gt(0.3).to_kind(Kind::Float);
        let _ = x.narrow(2, 0, 4).narrow(3, 0, 6).fill_(0.0);
        let want = min_pool_ignoring_zeros(&x, 2, 2, 0);
        let got = tch::no_grad(|| min_pool2_ignoring_zeros_fast(&x));
        assert!(got.equal(&want), "no-grad form");
        let cl = channels_last(&x);
        assert!(tch::no_grad(|| min_pool2_ignoring_zeros_fast(&cl)).equal(&want), "channels-last");
        let xs = x.detach().set_requires_grad(true);
        let got = min_pool2_ignoring_zeros_fast(&xs);
        assert!(got.equal(&want), "autograd form");
        let xr = x.detach().set_requires_grad(true);
        let w = Tensor::randn(want.size().as_slice(), opts);
        (&got * &w).sum(Kind::Float).backward();
        (min_pool_ignoring_zeros(&xr, 2, 2, 0) * &w).sum(Kind::Float).backward();
        assert!(xs.grad().equal(&xr.grad()), "gradients");

        // Awkward values, each alone in a window and beside ordinary ones: -0, NaN, +-inf and
        // values at and past the flag's threshold; NaN windows must stay NaN where the reference's do.
        let odd = [-0.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 5e29, 2e30, -3.0];
        let x = Tensor::randn([1, 2, 6, 2 * odd.len() as i64], opts);
        for (i, &v) in odd.iter().enumerate() {
            let c = 2 * i as i64;
            let _ = x.narrow(2, 0, 2).narrow(3, c, 2).fill_(0.0);
            let _ = x.narrow(2, 0, 1).narrow(3, c, 1).fill_(v);
            let _ = x.narrow(2, 2, 1).narrow(3, c, 1).fill_(v);
        }
        let want = min_pool_ignoring_zeros(&x, 2, 2, 0);
        for (name, input) in [("nchw", x.shallow_clone()), ("channels-last", channels_last(&x))] {
            let got = tch::no_grad(|| min_pool2_ignoring_zeros_fast(&input));
            assert!(got.isnan().equal(&want.isnan()), "{name}: NaN where the reference has NaN");
            let finite = |t: &Tensor| t.nan_to_num(-7.0, None, None);
            assert!(finite(&got).equal(&finite(&want)), "{name}: {got:?} against {want:?}");
        }
    }

    #[test]
    fn cat_channels_last_is_cat_in_channels_last_memory_with_gradients() {
        let _seeded = crate::seed_generator(6);
        let opts = (Kind::Float, Device::Cpu);
        let a = Tensor::randn([2, 1, 5, 7], opts).set_requires_grad(true);
        let b = channels_last(&Tensor::randn([2, 3, 5, 7], opts)).set_requires_grad(true);
        let got = cat_channels_last(&[&a, &b]);
        assert!(got.equal(&Tensor::cat(&[&a, &b], 1)), "values");
        assert!(is_channels_last(&got), "layout {:?}", got.stride());
        let w = Tensor::randn([2, 4, 5, 7], opts);
        (&got * &w).sum(Kind::Float).backward();
        assert!(a.grad().equal(&w.narrow(1, 0, 1)) && b.grad().equal(&w.narrow(1, 1, 3)), "gradients");
    }

    #[test]
    fn phase_convolution_equals_upsample_then_conv() {
        let _seeded = crate::seed_generator(4);
        let opts = (Kind::Float, Device::Cpu);
        let vs = tch::nn::VarStore::new(Device::Cpu);
        let conv = Conv::new(&vs.root(), 5, 7, 3, 1, Activation::Leaky(0.2));
        let x = Tensor::randn([2, 5, 9, 6], opts);
        let want = conv.forward(&upsample_nearest(&x, (18, 12)));
        let buf = Tensor::zeros([2, 9, 18, 12], opts);
        tch::no_grad(|| conv.upsample2_conv_into(&x, &buf));
        let got = buf.narrow(1, 0, 7);
        let d = (&got - &want).abs().max().double_value(&[]);
        assert!(d < 1e-5, "max |diff| {d}");
        assert_eq!(buf.narrow(1, 7, 2).abs().max().double_value(&[]), 0.0, "channels past c_out untouched");
    }

    #[test]
    fn xavier_std_matches_pytorch() {
        // xavier_normal_ on Conv2d(16, 32, 3): sqrt(2 / (16*9 + 32*9)).
        assert!((xavier_normal_std(16, 32, 3) - (2.0f64 / 432.0).sqrt()).abs() < 1e-15);
        let vs = tch::nn::VarStore::new(Device::Cpu);
        // Under the lock although any draw passes (36,864 samples: 5% is ~13 standard errors of a
        // std): an unlocked draw here would take values out of the seeded sequence of whichever
        // test of this binary holds the generator at that moment.
        let _seeded = crate::seed_generator(6);
        let conv = Conv::new(&vs.root(), 64, 64, 3, 1, Activation::Identity);
        let std = conv.conv.ws.std(true).double_value(&[]);
        let want = xavier_normal_std(64, 64, 3);
        assert!((std - want).abs() < 0.05 * want, "std {std} want {want}");
        assert!(conv.conv.bs.is_none());
    }
}
