//! The depth completion network f(I, g(...), K) for all four ablation variants.

use tch::{nn, Kind, Tensor};

use crate::config::{ModelConfig, OutputHead, Variant};
use crate::decoder::Decoder;
use crate::encoder::{EncoderOutput, KbnetEncoder};
use crate::error::ModelError;
use crate::front_end::SparseToDensePool;
use crate::layers::{channels_last, hw, ForwardPath};
use crate::mdr::MeshDepthRefinement;

/// The front end chosen by the variant.
// One per model, built once: the size difference of the variants costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum FrontEnd {
    /// KBNet's sparse-to-dense pool (P, P+L, P+L+M), variables under `front_end`.
    Pool(SparseToDensePool),
    /// The MDR module (P+L+M+R), variables under `mdr`.
    Mdr(MeshDepthRefinement),
}

/// Variable-name prefixes of the modules (for parameter counts and checkpoints).
pub const POOL_PREFIX: &str = "front_end";
pub const MDR_PREFIX: &str = "mdr";
pub const ENCODER_PREFIX: &str = "encoder";
pub const DECODER_PREFIX: &str = "decoder";

/// Smallest input the network takes: MDR pools twice (floor) and the encoder halves five times.
pub const MIN_INPUT_SIZE: i64 = 8;

/// KBNet (P, P+L, P+L+M) or Struct-MDC (P+L+M+R): front end, calibrated back-projection encoder,
/// decoder, and the output head depth = d_min / (sigmoid(logits) + d_min / d_max).
///
/// Inputs of `forward` by variant (see [`Variant`]): P and P+L take sparse feature depth and its
/// validity map, P+L+M takes mesh depth and the mesh mask (both through the sparse-to-dense pool),
/// P+L+M+R takes mesh depth and RGB through MDR, which derives its mask as z_m > 0 and ignores
/// `validity`. The image and K always feed the encoder.
#[derive(Debug)]
pub struct DepthCompletionModel {
    cfg: ModelConfig,
    front_end: FrontEnd,
    encoder: KbnetEncoder,
    decoder: Decoder,
}

impl DepthCompletionModel {
    /// Builds the network's variables under `path` (usually `vs.root()`). Call
    /// [`ModelConfig::validate`] first (or use [`DepthCompletionModel::try_new`]).
    pub fn new(path: &nn::Path, cfg: &ModelConfig) -> Self {
        let front_end = if cfg.variant.uses_mdr() {
            FrontEnd::Mdr(MeshDepthRefinement::new(&(path / MDR_PREFIX), cfg))
        } else {
            FrontEnd::Pool(SparseToDensePool::new(&(path / POOL_PREFIX), cfg))
        };
        DepthCompletionModel {
            cfg: cfg.clone(),
            front_end,
            encoder: KbnetEncoder::new(&(path / ENCODER_PREFIX), cfg),
            decoder: Decoder::new(&(path / DECODER_PREFIX), cfg),
        }
    }

    pub fn try_new(path: &nn::Path, cfg: &ModelConfig) -> Result<Self, ModelError> {
        cfg.validate()?;
        Ok(Self::new(path, cfg))
    }

    pub fn config(&self) -> &ModelConfig {
        &self.cfg
    }

    pub fn variant(&self) -> Variant {
        self.cfg.variant
    }

    /// The kind of the weights: float32, or float64 once the var store is cast
    /// (`VarStore::double`, training's `precision: float64`). Inputs must be of this kind.
    pub fn kind(&self) -> Kind {
        self.decoder.kind()
    }

    /// The front end's n-channel output (the encoder's depth input).
    pub fn front_end(&self, image: &Tensor, depth: &Tensor, validity: &Tensor) -> Tensor {
        self.front_end_with(ForwardPath::Fast, &channels_last(image), depth, validity).contiguous()
    }

    /// [`Self::front_end`] on the reference path.
    pub fn front_end_reference(&self, image: &Tensor, depth: &Tensor, validity: &Tensor) -> Tensor {
        self.front_end_with(ForwardPath::Reference, image, depth, validity)
    }

    pub(crate) fn front_end_with(&self, path: ForwardPath, image: &Tensor, depth: &Tensor, validity: &Tensor) -> Tensor {
        match &self.front_end {
            FrontEnd::Pool(p) => p.forward_path(depth, validity, path),
            FrontEnd::Mdr(m) => m.forward_path(image, depth, path),
        }
    }

    /// Front end + encoder: the skips and the latent (for inspecting every level's shape).
    pub fn encode(&self, image: &Tensor, depth: &Tensor, validity: &Tensor, k: &Tensor) -> EncoderOutput {
        let image = channels_last(image);
        let features = self.front_end_with(ForwardPath::Fast, &image, depth, validity);
        let enc = self.encoder.encode(&image, &features, k);
        EncoderOutput { skips: enc.skips.iter().map(|s| s.contiguous()).collect(), latent: enc.latent.contiguous() }
    }

    /// [`Self::encode`] on the reference path.
    pub fn encode_reference(&self, image: &Tensor, depth: &Tensor, validity: &Tensor, k: &Tensor) -> EncoderOutput {
        let features = self.front_end_reference(image, depth, validity);
        self.encoder.encode_reference(image, &features, k)
    }

    /// Decoder outputs of every block (1/16 .. full) and the logits, for shape inspection.
    pub fn decode_all(&self, enc: &EncoderOutput, full: (i64, i64)) -> Vec<Tensor> {
        self.decoder.decode_all(enc, full)
    }

    /// The output head: logits -> depth in (d_min d_max / (d_max + d_min), d_max).
    pub fn depth_from_logits(&self, logits: &Tensor) -> Tensor {
        let d_min = self.cfg.d_min;
        (logits.sigmoid() + d_min / self.cfg.d_max).reciprocal() * d_min
    }

    /// `image` \[B,3,H,W\] in \[0,1\]; `depth` \[B,1,H,W\] metres (sparse depth for P/P+L, mesh depth for
    /// P+L+M/P+L+M+R, 0 = none); `validity` \[B,1,H,W\] 0/1 (validity map or mesh mask; unused by
    /// P+L+M+R); `k` \[B,3,3\] pinhole intrinsics of this image ([`crate::pinhole_inverse`]: only
    /// fx, s, cx, fy, cy are read) -> dense depth \[B,1,H,W\] metres.
    ///
    /// Inputs are not checked (libtorch panics on inconsistent shapes); [`Self::try_forward`] checks.
    ///
    /// This is the fast path; [`Self::forward_reference`] computes the same function the
    /// straightforward way (outputs equal up to float rounding, both differentiable).
    pub fn forward(&self, image: &Tensor, depth: &Tensor, validity: &Tensor, k: &Tensor) -> Tensor {
        self.forward_with(ForwardPath::Fast, image, depth, validity, k)
    }

    /// The reference forward: each layer as the authors' code writes it (square pools, upsampling
    /// before convolving, every concatenation built). Slower; kept to check and time the fast path.
    pub fn forward_reference(&self, image: &Tensor, depth: &Tensor, validity: &Tensor, k: &Tensor) -> Tensor {
        self.forward_with(ForwardPath::Reference, image, depth, validity, k)
    }

    pub(crate) fn forward_with(&self, path: ForwardPath, image: &Tensor, depth: &Tensor, validity: &Tensor, k: &Tensor) -> Tensor {
        self.forward_stages(path, image, depth, validity, k, |_| {})
    }

    /// The multiply-adds of the (fast) forward's front end, encoder and decoder with the head
    /// ([`crate::macs::count_macs`]).
    pub fn macs_by_stage(&self, image: &Tensor, depth: &Tensor, validity: &Tensor, k: &Tensor) -> [u64; 3] {
        let mut at = [0u64; 3];
        let _ = tch::no_grad(|| {
            crate::macs::count_macs(|| {
                self.forward_stages(ForwardPath::Fast, image, depth, validity, k, |stage| at[stage] = crate::macs::macs_so_far())
            })
        });
        [at[0], at[1] - at[0], at[2] - at[1]]
    }

    /// [`Self::forward_with`] with the milliseconds spent in the front end, the encoder and the
    /// decoder with the head (for the benchmark's per-stage table). On CUDA each stage's clock is
    /// read after the device has finished the stage ([`crate::host::synchronize`]), not when its
    /// kernels have been queued; the training forward does not time its stages, so it never waits.
    pub(crate) fn forward_staged(
        &self,
        path: ForwardPath,
        image: &Tensor,
        depth: &Tensor,
        validity: &Tensor,
        k: &Tensor,
    ) -> (Tensor, [f64; 3]) {
        let device = image.device();
        let mut ms = [0.0; 3];
        let mut start = std::time::Instant::now();
        let out = self.forward_stages(path, image, depth, validity, k, |stage| {
            crate::host::synchronize(device);
            ms[stage] = start.elapsed().as_secs_f64() * 1e3;
            start = std::time::Instant::now();
        });
        (out, ms)
    }

    /// The forward, calling `stage_done` with 0, 1 and 2 after the front end, the encoder and the
    /// decoder with the head.
    ///
    /// The fast path stores activations channels-last from the image on (oneDNN's convolutions then
    /// skip their layout conversions); the output is the same [B,1,H,W] tensor either way.
    fn forward_stages(
        &self,
        path: ForwardPath,
        image: &Tensor,
        depth: &Tensor,
        validity: &Tensor,
        k: &Tensor,
        mut stage_done: impl FnMut(usize),
    ) -> Tensor {
        let full = hw(image);
        let image = match path {
            ForwardPath::Reference => image.shallow_clone(),
            ForwardPath::Fast => channels_last(image),
        };
        let features = self.front_end_with(path, &image, depth, validity);
        stage_done(0);
        let logits = match path {
            ForwardPath::Reference => {
                let enc = self.encoder.encode_reference(&image, &features, k);
                stage_done(1);
                self.decoder.decode(&enc, full)
            }
            ForwardPath::Fast => {
                let enc = self.encoder.encode_parts(&image, &features, k, path);
                stage_done(1);
                self.decoder.decode_parts_fast(&enc, full).contiguous()
            }
        };
        let out = self.head(&logits, depth);
        stage_done(2);
        out
    }

    /// The output head ([`OutputHead`]) on the decoder's output; `depth` is the forward's input
    /// depth (the mesh depth, for the mesh-residual head).
    pub fn head(&self, outputs: &Tensor, depth: &Tensor) -> Tensor {
        match self.cfg.output_head {
            OutputHead::Depth => self.depth_from_logits(outputs),
            OutputHead::MeshResidual => {
                // The paper's head where nothing reaches: a frame without mesh.
                let network = self.depth_from_logits(&outputs.narrow(1, 0, 1));
                let base = fill_outward(depth);
                let factor = (outputs.narrow(1, 1, 1).tanh() * std::f64::consts::LN_2).exp();
                (&base * factor).where_self(&base.gt(0.0), &network)
            }
        }
    }

    /// `forward` after checking shapes, kinds and devices.
    pub fn try_forward(&self, image: &Tensor, depth: &Tensor, validity: &Tensor, k: &Tensor) -> Result<Tensor, ModelError> {
        check_inputs_of_kind(image, depth, validity, k, self.kind())?;
        Ok(self.forward(image, depth, validity, k))
    }
}

/// `depth` \[B,1,H,W\] (0: none) with its empty pixels filled outward from the others, ring by
/// ring: each pass gives every empty pixel next to filled ones the mean of its filled 3x3
/// neighbours, until none is left (an image without depth stays 0). The dense base of the
/// mesh-residual head: the mesh inside its hull, about its nearest depth outside. No gradient
/// (the input depth has none).
pub fn fill_outward(depth: &Tensor) -> Tensor {
    tch::no_grad(|| {
        let mut d = depth.detach();
        let ones = Tensor::ones([1, 1, 3, 3], (d.kind(), d.device()));
        let (h, w) = (d.size()[2], d.size()[3]);
        // Each pass reaches one ring further; an image is filled after at most max(H, W) passes.
        for pass in 0..h.max(w) {
            let filled = d.gt(0.0).to_kind(d.kind());
            if pass % 8 == 0 && filled.min().double_value(&[]) > 0.0 {
                break;
            }
            let sum = d.conv2d(&ones, None::<Tensor>, [1, 1], [1, 1], [1, 1], 1);
            let count = filled.conv2d(&ones, None::<Tensor>, [1, 1], [1, 1], [1, 1], 1);
            let mean = &sum / count.clamp_min(1.0);
            d = d.where_self(&filled.gt(0.0), &mean);
        }
        d
    })
}

/// Checks the forward inputs: float32 on one device, \[B,3,H,W\], \[B,1,H,W\] twice, \[B,3,3\], H and W at
/// least [`MIN_INPUT_SIZE`].
pub fn check_inputs(image: &Tensor, depth: &Tensor, validity: &Tensor, k: &Tensor) -> Result<(), ModelError> {
    check_inputs_of_kind(image, depth, validity, k, Kind::Float)
}

/// [`check_inputs`] for a network whose weights are of `kind` (float32 or float64).
pub fn check_inputs_of_kind(image: &Tensor, depth: &Tensor, validity: &Tensor, k: &Tensor, kind: Kind) -> Result<(), ModelError> {
    let is = image.size();
    let err = |what: &'static str, expected: String, got: &Tensor| {
        Err(ModelError::InvalidInput { what, expected, got: format!("{:?} {:?} on {:?}", got.size(), got.kind(), got.device()) })
    };
    if is.len() != 4 || is[1] != 3 || is[2] < MIN_INPUT_SIZE || is[3] < MIN_INPUT_SIZE {
        return err("image", format!("[B,3,H,W] with H, W >= {MIN_INPUT_SIZE}"), image);
    }
    let (b, h, w) = (is[0], is[2], is[3]);
    for (what, t) in [("image", image), ("depth", depth), ("validity", validity), ("intrinsics", k)] {
        if t.kind() != kind || t.device() != image.device() {
            return err(what, format!("{kind:?} on {:?}", image.device()), t);
        }
    }
    for (what, t) in [("depth", depth), ("validity", validity)] {
        if t.size() != [b, 1, h, w] {
            return err(what, format!("[{b},1,{h},{w}]"), t);
        }
    }
    if k.size() != [b, 3, 3] {
        return err("intrinsics", format!("[{b},3,3]"), k);
    }
    Ok(())
}
