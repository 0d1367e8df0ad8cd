//! The mesh depth refinement (MDR) module (paper section III-C, docs/method.md §4): the front end of
//! P+L+M+R, replacing KBNet's sparse-to-dense pool.

use tch::{nn, Tensor};

use crate::config::ModelConfig;
use crate::layers::{
    cat_channels_last, channels_last, hw, max_pool, min_pool2_ignoring_zeros_fast, min_pool_ignoring_zeros, upsample_bilinear, Activation,
    Conv, ForwardPath,
};

/// MDR with n = `front_end_channels` (8); all 3x3 convolutions unless noted, LeakyReLU 0.2, tanh on
/// the last layer.
///
/// ```text
/// mask = z_m / (z_m + 1e-6)
/// a  = cat(conv_depth1(z_m) 1->n, conv_image([RGB, mask]) 4->n)          2n @1
/// b  = conv_depth2(a) 2n->2n;  h1 = cat(a, b)                            4n @1
/// p1 = cat(maxpool2x2(h1), minpool2x2(h1))                               8n @1/2
/// c3 = conv_pool1(p1) 8n->4n;  c4 = conv_pool2(c3) 4n->4n;  u1 = bilinear(c4)   4n @1
/// h2 = cat(c3, c4);  p2 = cat(maxpool(h2), minpool(h2))                 16n @1/4
/// c5, c6, c7 = conv_pool3 16n->8n, conv_pool4 8n->8n, conv_pool5 8n->8n; u2 = bilinear(c7)  8n @1
/// out = tanh(1x1 n->n (1x1 2n->n (1x1 14n->2n (cat(b, u1, u2)))))        n @1
/// ```
///
/// Choices the paper leaves open, from the authors' `RefineMeshDepth`:
/// - the mask is the authors' soft `z / (z + 1e-6)` (0 where there is no mesh, 1 - 1e-6 / z inside),
///   not a binary `z_m > 0`: their released weights saw it, and the two differ by < 1e-5;
/// - pooling is 2x2/2 without padding, floor mode (PyTorch default): an odd row/column is dropped
///   there and the bilinear upsampling restores the full size;
/// - bilinear upsampling with align_corners = false;
/// - min-pool ignores exact zeros (zero activations), as the sparse-to-dense pool does.
#[derive(Debug)]
pub struct MeshDepthRefinement {
    conv_depth1: Conv,
    conv_image: Conv,
    conv_depth2: Conv,
    conv_pool1: Conv,
    conv_pool2: Conv,
    conv_pool3: Conv,
    conv_pool4: Conv,
    conv_pool5: Conv,
    conv_last1: Conv,
    conv_last2: Conv,
    conv_last3: Conv,
}

impl MeshDepthRefinement {
    pub fn new(path: &nn::Path, cfg: &ModelConfig) -> Self {
        let n = cfg.front_end_channels;
        let act = Activation::Leaky(cfg.leaky_relu_slope);
        let c = |name: &str, i, o, k, a| Conv::new(&(path / name), i, o, k, 1, a);
        MeshDepthRefinement {
            conv_depth1: c("conv_depth1", 1, n, 3, act),
            conv_image: c("conv_image", 4, n, 3, act),
            conv_depth2: c("conv_depth2", 2 * n, 2 * n, 3, act),
            conv_pool1: c("conv_pool1", 8 * n, 4 * n, 3, act),
            conv_pool2: c("conv_pool2", 4 * n, 4 * n, 3, act),
            conv_pool3: c("conv_pool3", 16 * n, 8 * n, 3, act),
            conv_pool4: c("conv_pool4", 8 * n, 8 * n, 3, act),
            conv_pool5: c("conv_pool5", 8 * n, 8 * n, 3, act),
            conv_last1: c("conv_last1", 2 * n + 4 * n + 8 * n, 2 * n, 1, act),
            conv_last2: c("conv_last2", 2 * n, n, 1, act),
            conv_last3: c("conv_last3", n, n, 1, Activation::Tanh),
        }
    }

    /// Parallel 2x2/2 max- and min-pooling (min ignoring zeros), concatenated [max, min].
    fn parallel_pool(x: &Tensor) -> Tensor {
        Tensor::cat(&[max_pool(x, 2, 2, 0), min_pool_ignoring_zeros(x, 2, 2, 0)], 1)
    }

    /// `image` \[B,3,H,W\] in \[0,1\], `mesh_depth` \[B,1,H,W\] metres (0 outside the hull) -> [B, n, H, W].
    pub fn forward(&self, image: &Tensor, mesh_depth: &Tensor) -> Tensor {
        self.forward_fast(image, mesh_depth)
    }

    pub(crate) fn forward_path(&self, image: &Tensor, mesh_depth: &Tensor, path: ForwardPath) -> Tensor {
        match path {
            ForwardPath::Reference => self.forward_reference(image, mesh_depth),
            ForwardPath::Fast => self.forward_fast(image, mesh_depth),
        }
    }

    /// [`Self::parallel_pool`] of the concatenation of `parts`, without concatenating them first
    /// (pools act per channel): [max(parts...), min(parts...)].
    fn parallel_pool_parts(parts: &[&Tensor]) -> Tensor {
        let mut pooled: Vec<Tensor> = parts.iter().map(|t| max_pool(t, 2, 2, 0)).collect();
        pooled.extend(parts.iter().map(|t| min_pool2_ignoring_zeros_fast(t)));
        Tensor::cat(&pooled, 1)
    }

    /// The fast forward: the full-resolution concatenations `h1` and `[b, u1, u2]` are never built.
    /// The pools run on `a` and `b` apart; `conv_last1` (1x1, linear before its activation) is split
    /// by input channels, and its parts on `c4` and `c7` run at their own resolution before the
    /// bilinear upsampling (a 1x1 convolution commutes with it: both are linear, one across channels,
    /// one across pixels), so 16 channels are upsampled instead of 96.
    fn forward_fast(&self, image: &Tensor, mesh_depth: &Tensor) -> Tensor {
        let p = ForwardPath::Fast;
        let size = hw(mesh_depth);
        let md = channels_last(mesh_depth);
        let mesh_depth = &md;
        let mask = mesh_depth / (mesh_depth + 1e-6);
        let parts = [self.conv_depth1.forward_path(mesh_depth, p), self.conv_image.forward_path(&Tensor::cat(&[image, &mask], 1), p)];
        // Inference on the CPU: `a` channels-last whatever its parts' layouts (the 1-channel
        // depth's convolution gives NCHW), so every layer after it runs channels-last, where its
        // pools are several times faster (a paper-size forward 0.77 of the time). Training keeps
        // NCHW: there the backward of the same layers channels-last is slower than the forward
        // gains (a paper-size step 1.2-1.4 times the time). A GPU keeps NCHW too: not measured there.
        let channels_last_here = !parts[0].requires_grad() && parts[0].device() == tch::Device::Cpu;
        let a = if channels_last_here { cat_channels_last(&[&parts[0], &parts[1]]) } else { Tensor::cat(&parts, 1) };
        let b = self.conv_depth2.forward_path(&a, p);

        let c3 = self.conv_pool1.forward_path(&Self::parallel_pool_parts(&[&a, &b]), p);
        let c4 = self.conv_pool2.forward_path(&c3, p);
        let c5 = self.conv_pool3.forward_path(&Self::parallel_pool_parts(&[&c3, &c4]), p);
        let c6 = self.conv_pool4.forward_path(&c5, p);
        let c7 = self.conv_pool5.forward_path(&c6, p);

        let w = self.conv_last1.weight();
        let (nb, n4, n7) = (b.size()[1], c4.size()[1], c7.size()[1]);
        let lin = |x: &Tensor, from: i64, n: i64| {
            let part = w.narrow(1, from, n);
            let y = x.conv2d(&part, None::<Tensor>, [1, 1], [0, 0], [1, 1], 1);
            crate::macs::record_conv(&y, &part);
            y
        };
        let pre = lin(&b, 0, nb) + upsample_bilinear(&lin(&c4, nb, n4), size) + upsample_bilinear(&lin(&c7, nb + n4, n7), size);
        let x = self.conv_last1.activation().apply_fast(&pre);
        self.conv_last3.forward_path(&self.conv_last2.forward_path(&x, p), p)
    }

    /// The straightforward forward (the reference of [`Self::forward`]).
    pub fn forward_reference(&self, image: &Tensor, mesh_depth: &Tensor) -> Tensor {
        let size = hw(mesh_depth);
        let mask = mesh_depth / (mesh_depth + 1e-6);
        let a = Tensor::cat(&[self.conv_depth1.forward(mesh_depth), self.conv_image.forward(&Tensor::cat(&[image, &mask], 1))], 1);
        let b = self.conv_depth2.forward(&a);
        let h1 = Tensor::cat(&[&a, &b], 1);

        let c3 = self.conv_pool1.forward(&Self::parallel_pool(&h1));
        let c4 = self.conv_pool2.forward(&c3);
        let u1 = upsample_bilinear(&c4, size);
        let h2 = Tensor::cat(&[&c3, &c4], 1);

        let c5 = self.conv_pool3.forward(&Self::parallel_pool(&h2));
        let c6 = self.conv_pool4.forward(&c5);
        let c7 = self.conv_pool5.forward(&c6);
        let u2 = upsample_bilinear(&c7, size);

        let x = Tensor::cat(&[b, u1, u2], 1);
        self.conv_last3.forward(&self.conv_last2.forward(&self.conv_last1.forward(&x)))
    }
}
