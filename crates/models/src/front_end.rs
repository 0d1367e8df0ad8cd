//! KBNet's sparse-to-dense pool: the front end of the P, P+L and P+L+M variants.

use tch::{nn, Tensor};

use crate::config::ModelConfig;
use crate::layers::{
    channels_last, max_pool, max_pool_separable, min_pool_ignoring_zeros, negated_zero_flagged, unflag_min, Activation, Conv, ForwardPath,
};

/// Densifies `[depth, validity]` with min- and max-pools of several kernel sizes (stride 1, same
/// padding) on the depth channel, mixes the pyramid with 1x1 convolutions, re-attaches the raw two
/// channels and fuses with a 3x3 convolution.
///
/// Channels: pyramid (|min| + |max|, 5 on VOID) -> 1x1 -> n -> 1x1 -> n -> 1x1 -> n; concat raw 2
/// -> n + 2 -> 3x3 -> n (n = 8). Every convolution is followed by LeakyReLU (as in KBNet's code).
/// Variables live under `path`: `pool_conv{i}.weight`, `conv.weight`.
#[derive(Debug)]
pub struct SparseToDensePool {
    min_pool_sizes: Vec<i64>,
    max_pool_sizes: Vec<i64>,
    pool_convs: Vec<Conv>,
    conv: Conv,
}

impl SparseToDensePool {
    pub fn new(path: &nn::Path, cfg: &ModelConfig) -> Self {
        let act = Activation::Leaky(cfg.leaky_relu_slope);
        let n = cfg.front_end_channels;
        let mut c_in = (cfg.min_pool_sizes.len() + cfg.max_pool_sizes.len()) as i64;
        let pool_convs = (0..cfg.n_pool_convs)
            .map(|i| {
                let conv = Conv::new(&(path / format!("pool_conv{i}")), c_in, n, 1, 1, act);
                c_in = n;
                conv
            })
            .collect();
        let conv = Conv::new(&(path / "conv"), n + 2, n, 3, 1, act);
        SparseToDensePool { min_pool_sizes: cfg.min_pool_sizes.clone(), max_pool_sizes: cfg.max_pool_sizes.clone(), pool_convs, conv }
    }

    /// The pool pyramid alone: [B, |min| + |max|, H, W], min-pools first (in configured order).
    pub fn pyramid(&self, depth: &Tensor) -> Tensor {
        let mut levels = Vec::with_capacity(self.min_pool_sizes.len() + self.max_pool_sizes.len());
        for &k in &self.min_pool_sizes {
            levels.push(min_pool_ignoring_zeros(depth, k, 1, k / 2));
        }
        for &k in &self.max_pool_sizes {
            levels.push(max_pool(depth, k, 1, k / 2));
        }
        Tensor::cat(&levels, 1)
    }

    /// [`Self::pyramid`] with separable pools (row then column, O(k) a pixel; exactly equal), the
    /// zero-flagged negation shared by the min-pools.
    pub fn pyramid_fast(&self, depth: &Tensor) -> Tensor {
        let mut levels = Vec::with_capacity(self.min_pool_sizes.len() + self.max_pool_sizes.len());
        if !self.min_pool_sizes.is_empty() {
            let neg = negated_zero_flagged(depth);
            for &k in &self.min_pool_sizes {
                levels.push(unflag_min(&max_pool_separable(&neg, k)));
            }
        }
        for &k in &self.max_pool_sizes {
            levels.push(max_pool_separable(depth, k));
        }
        Tensor::cat(&levels, 1)
    }

    /// `depth` \[B,1,H,W\] metres (0 = none), `validity` \[B,1,H,W\] 0/1 -> [B, n, H, W].
    pub fn forward(&self, depth: &Tensor, validity: &Tensor) -> Tensor {
        self.forward_path(depth, validity, ForwardPath::Fast)
    }

    /// The straightforward forward (square pools), kept as the reference of [`Self::forward`].
    pub fn forward_reference(&self, depth: &Tensor, validity: &Tensor) -> Tensor {
        self.forward_path(depth, validity, ForwardPath::Reference)
    }

    pub(crate) fn forward_path(&self, depth: &Tensor, validity: &Tensor, path: ForwardPath) -> Tensor {
        let mut x = match path {
            ForwardPath::Reference => self.pyramid(depth),
            ForwardPath::Fast => self.pyramid_fast(depth),
        };
        if path == ForwardPath::Fast {
            x = channels_last(&x);
        }
        for conv in &self.pool_convs {
            x = conv.forward_path(&x, path);
        }
        let (d, v) = if path == ForwardPath::Fast {
            (channels_last(depth), channels_last(validity))
        } else {
            (depth.shallow_clone(), validity.shallow_clone())
        };
        self.conv.forward_path(&Tensor::cat(&[x, d, v], 1), path)
    }
}
