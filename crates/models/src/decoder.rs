//! KBNet's decoder: five up-sampling blocks with skips, a 3x3 output convolution (logits).

use tch::{nn, Tensor};

use crate::config::{ModelConfig, OutputHead};
use crate::encoder::{encoder_channels, EncoderOutput, EncoderParts};
use crate::layers::{copy_into_channels, empty_maps, hw, is_channels_last, upsample_nearest, Activation, Conv, ForwardPath};

/// One block: nearest upsample to the target size, 3x3 conv (`up_conv`), concatenate the skip (if
/// any), 3x3 conv (`conv`). Both convolutions LeakyReLU (KBNet's `UpConv2d` + `Conv2d`).
#[derive(Debug)]
pub struct DecoderBlock {
    up_conv: Conv,
    conv: Conv,
}

impl DecoderBlock {
    pub(crate) fn new(path: &nn::Path, c_in: i64, c_skip: i64, c_out: i64, act: Activation) -> Self {
        DecoderBlock {
            up_conv: Conv::new(&(path / "up_conv"), c_in, c_out, 3, 1, act),
            conv: Conv::new(&(path / "conv"), c_out + c_skip, c_out, 3, 1, act),
        }
    }

    pub fn forward(&self, x: &Tensor, skip: Option<&Tensor>, size: (i64, i64)) -> Tensor {
        let up = self.up_conv.forward(&upsample_nearest(x, size));
        match skip {
            Some(s) => self.conv.forward(&Tensor::cat(&[&up, s], 1)),
            None => self.conv.forward(&up),
        }
    }

    /// The fast forward with the skip given in parts (`[]` for none). When `size` is exactly twice
    /// `x`'s, the upsampling and `up_conv` run as four 2x2 phase convolutions at `x`'s size
    /// ([`Conv::upsample2_conv_into`]), written with the skip into one buffer (no separate
    /// upsampled map, no second concatenation); otherwise (odd sizes) nearest upsampling as the
    /// reference, then one concatenation.
    pub(crate) fn forward_fast(&self, x: &Tensor, skip: &[&Tensor], size: (i64, i64)) -> Tensor {
        let p = ForwardPath::Fast;
        let (h, w) = hw(x);
        let input = if size == (2 * h, 2 * w) {
            let c_up = self.up_conv.weight().size()[0];
            let c_skip: i64 = skip.iter().map(|t| t.size()[1]).sum();
            let buf = empty_maps(x, c_up + c_skip, size, is_channels_last(x));
            self.up_conv.upsample2_conv_into(x, &buf);
            copy_into_channels(&buf, c_up, skip);
            buf
        } else {
            let up = self.up_conv.forward_path(&upsample_nearest(x, size), p);
            if skip.is_empty() {
                up
            } else {
                let mut parts = vec![up];
                parts.extend(skip.iter().map(|t| t.shallow_clone()));
                Tensor::cat(&parts, 1)
            }
        };
        self.conv.forward_path(&input, p)
    }
}

/// Blocks `block4` (1/32 -> 1/16, skip 1/16) ... `block1` (-> 1/2, skip 1/2), `block0` (-> full
/// resolution, no skip), then `output`: 3x3 f_dec\[4\] -> 1, linear. With the default filters:
/// 512 -> 256 (+512 skip), 256 -> 128 (+256), 128 -> 128 (+128), 128 -> 64 (+64), 64 -> 12, 12 -> 1.
#[derive(Debug)]
pub struct Decoder {
    blocks: Vec<DecoderBlock>,
    output: Conv,
    /// The mesh-residual head's second output (`output_residual`), when the head has one.
    residual: Option<Conv>,
}

impl Decoder {
    /// The kind of the weights.
    pub(crate) fn kind(&self) -> tch::Kind {
        self.output.kind()
    }

    pub fn new(path: &nn::Path, cfg: &ModelConfig) -> Self {
        let act = Activation::Leaky(cfg.leaky_relu_slope);
        let (skips, latent) = encoder_channels(cfg);
        let f = &cfg.decoder_filters;
        let mut c_in = latent;
        let blocks = (0..5)
            .map(|i| {
                // Block i runs at level 4 - i; its skip is encoder skip 3 - i (none for the last).
                let c_skip = if i < 4 { skips[3 - i] } else { 0 };
                let b = DecoderBlock::new(&(path / format!("block{}", 4 - i)), c_in, c_skip, f[i], act);
                c_in = f[i];
                b
            })
            .collect();
        let output = Conv::new(&(path / "output"), f[4], 1, 3, 1, Activation::Identity);
        // Made after every random draw, and drawing none: the other weights are those of the
        // paper's head at the same seed.
        let residual = (cfg.output_head == OutputHead::MeshResidual)
            .then(|| Conv::zeroed(&(path / "output_residual"), f[4], 1, 3, Activation::Identity));
        Decoder { blocks, output, residual }
    }

    /// The output convolutions on the last block's features: the logits \[B,1,H,W\], or with a
    /// mesh-residual head \[B,2,H,W\] (logits, residual).
    fn outputs(&self, x: &Tensor, path: ForwardPath) -> Tensor {
        let logits = self.output.forward_path(x, path);
        match &self.residual {
            None => logits,
            Some(r) => Tensor::cat(&[logits, r.forward_path(x, path)], 1),
        }
    }

    /// Per-block outputs from 1/16 to full resolution, then the logits \[B,1,H,W\] last.
    pub fn decode_all(&self, enc: &EncoderOutput, full: (i64, i64)) -> Vec<Tensor> {
        let mut outs = Vec::with_capacity(6);
        let mut x = enc.latent.shallow_clone();
        for (i, block) in self.blocks.iter().enumerate() {
            let skip = if i < 4 { Some(&enc.skips[3 - i]) } else { None };
            let size = skip.map(crate::layers::hw).unwrap_or(full);
            x = block.forward(&x, skip, size);
            outs.push(x.shallow_clone());
        }
        outs.push(self.outputs(&x, ForwardPath::Reference));
        outs
    }

    /// Logits [B,1,H,W] from the encoder's parts, on the fast path.
    pub(crate) fn decode_parts_fast(&self, enc: &EncoderParts, full: (i64, i64)) -> Tensor {
        let mut x = enc.latent.shallow_clone();
        for (i, block) in self.blocks.iter().enumerate() {
            let (skip, size): (Vec<&Tensor>, _) = if i < 4 {
                let (f, d) = &enc.skips[3 - i];
                (vec![f, d], hw(f))
            } else {
                (vec![], full)
            };
            x = block.forward_fast(&x, &skip, size);
        }
        self.outputs(&x, ForwardPath::Fast)
    }

    /// Logits \[B,1,H,W\] at full resolution (the reference path).
    pub fn decode(&self, enc: &EncoderOutput, full: (i64, i64)) -> Tensor {
        let mut x = enc.latent.shallow_clone();
        for (i, block) in self.blocks.iter().enumerate() {
            let skip = if i < 4 { Some(&enc.skips[3 - i]) } else { None };
            let size = skip.map(crate::layers::hw).unwrap_or(full);
            x = block.forward(&x, skip, size);
        }
        self.outputs(&x, ForwardPath::Reference)
    }
}
