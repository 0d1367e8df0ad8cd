//! The pose network (training only): relative camera motion between I_t and a neighbour I_t'.

use tch::nn::{self, ModuleT};
use tch::Tensor;

use crate::config::PoseNetConfig;
use crate::layers::{max_pool, Activation, Conv};

/// Convolution (bias-free, Xavier normal) + batch norm + optional ReLU.
#[derive(Debug)]
struct ConvBn {
    conv: Conv,
    bn: nn::BatchNorm,
    relu: bool,
}

impl ConvBn {
    fn new(path: &nn::Path, c_in: i64, c_out: i64, k: i64, stride: i64, relu: bool) -> Self {
        // PyTorch's BatchNorm2d starts at weight 1, bias 0 (tch's default weight init is U(0, 1)).
        let bn_cfg = nn::BatchNormConfig { ws_init: nn::Init::Const(1.0), bs_init: nn::Init::Const(0.0), ..Default::default() };
        ConvBn {
            conv: Conv::new(&(path / "conv"), c_in, c_out, k, stride, Activation::Identity),
            bn: nn::batch_norm2d(path / "bn", c_out, bn_cfg),
            relu,
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let y = self.bn.forward_t(&self.conv.linear(x), train);
        if self.relu {
            y.relu()
        } else {
            y
        }
    }
}

/// A ResNet basic block as in KBNet's `ResNetBlock`: conv1 3x3/s (BN, ReLU), conv2 3x3 (BN, ReLU),
/// plus the input (through a 1x1/s projection without BN where the shape changes), then ReLU.
/// (KBNet activates conv2 before the sum; torchvision does not. We follow KBNet.) The projection is
/// only built where it is used; KBNet builds one in every block.
#[derive(Debug)]
struct ResBlock {
    conv1: ConvBn,
    conv2: ConvBn,
    projection: Option<Conv>,
}

impl ResBlock {
    fn new(path: &nn::Path, c_in: i64, c_out: i64, stride: i64) -> Self {
        let projection =
            (c_in != c_out || stride != 1).then(|| Conv::new(&(path / "projection"), c_in, c_out, 1, stride, Activation::Identity));
        ResBlock {
            conv1: ConvBn::new(&(path / "conv1"), c_in, c_out, 3, stride, true),
            conv2: ConvBn::new(&(path / "conv2"), c_out, c_out, 3, 1, true),
            projection,
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let y = self.conv2.forward_t(&self.conv1.forward_t(x, train), train);
        let shortcut = match &self.projection {
            Some(p) => p.forward(x),
            None => x.shallow_clone(),
        };
        (y + shortcut).relu()
    }
}

/// ResNet-18-style pose network on [I_t, I_t'] (6 channels).
///
/// Encoder: 7x7/2 stem (BN, ReLU) 6 -> f\[0\], 3x3/2 max-pool, stages of `blocks[i]` residual blocks
/// f\[i\] -> f[i+1] (stride 1 for the first stage, 2 after). Decoder: 3x3/2 convolutions with BN and
/// ReLU (256, 256), 1x1 to 6 (no BN, no activation), spatial mean, times 0.01. The first three
/// numbers are an axis-angle rotation, the last three a translation; pose = T * R.
///
/// Variables under `path`: `stem`, `stage{s}.block{b}.{conv1,conv2,projection}`, `decoder{i}`,
/// `output`; batch norm keeps running statistics (`running_mean`, `running_var`, not trained).
#[derive(Debug)]
pub struct PoseNet {
    stem: ConvBn,
    stages: Vec<Vec<ResBlock>>,
    decoder: Vec<ConvBn>,
    output: Conv,
    output_scale: f64,
}

impl PoseNet {
    pub fn new(path: &nn::Path, cfg: &PoseNetConfig) -> Self {
        let f = &cfg.encoder_filters;
        let stem = ConvBn::new(&(path / "stem"), 6, f[0], 7, 2, true);
        let stages = cfg
            .blocks
            .iter()
            .enumerate()
            .map(|(s, &n)| {
                (0..n)
                    .map(|b| {
                        let (c_in, stride) = if b == 0 { (f[s], if s == 0 { 1 } else { 2 }) } else { (f[s + 1], 1) };
                        ResBlock::new(&(path / format!("stage{s}") / format!("block{b}")), c_in, f[s + 1], stride)
                    })
                    .collect()
            })
            .collect();
        let mut c_in = *f.last().unwrap_or(&6);
        let decoder = cfg
            .decoder_filters
            .iter()
            .enumerate()
            .map(|(i, &c)| {
                let l = ConvBn::new(&(path / format!("decoder{i}")), c_in, c, 3, 2, true);
                c_in = c;
                l
            })
            .collect();
        let output = Conv::new(&(path / "output"), c_in, 6, 1, 1, Activation::Identity);
        PoseNet { stem, stages, decoder, output, output_scale: cfg.output_scale }
    }

    /// The 6 pose parameters \[B,6\]: (axis-angle rx, ry, rz, translation tx, ty, tz).
    pub fn forward_params(&self, image_t: &Tensor, image_tp: &Tensor, train: bool) -> Tensor {
        let x = Tensor::cat(&[image_t, image_tp], 1);
        let mut x = max_pool(&self.stem.forward_t(&x, train), 3, 2, 1);
        for stage in &self.stages {
            for block in stage {
                x = block.forward_t(&x, train);
            }
        }
        for layer in &self.decoder {
            x = layer.forward_t(&x, train);
        }
        let y = self.output.forward(&x);
        let kind = y.kind();
        y.mean_dim([2i64, 3].as_slice(), false, kind) * self.output_scale
    }

    /// Pose of I_t' relative to I_t as \[B,4,4\] = T(t) * R(r); `train` switches batch norm statistics.
    pub fn forward_t(&self, image_t: &Tensor, image_tp: &Tensor, train: bool) -> Tensor {
        pose_from_params(&self.forward_params(image_t, image_tp, train))
    }
}

/// Rotation matrices \[B,3,3\] from axis-angle vectors \[B,3\] by Rodrigues' formula
/// R = I + A(θ) \[r\]x + B(θ) \[r\]x², A = sin θ / θ, B = (1 - cos θ) / θ².
///
/// Differentiable everywhere and stable near θ = 0: below θ = 0.01 A and B come from their Taylor
/// series in θ² (error < 1e-15), and the exact branch sees θ clamped away from 0, so neither branch
/// produces NaN gradients. B uses 2 sin²(θ/2) / θ² (no cancellation in 1 - cos θ).
pub fn rotation_from_axis_angle(r: &Tensor) -> Tensor {
    const SMALL: f64 = 1e-4; // θ² threshold (θ = 0.01)
    let b = r.size()[0];
    let opts = (r.kind(), r.device());
    let theta2 = (r * r).sum_dim_intlist([1i64].as_slice(), true, r.kind()).view([b, 1, 1]);
    let theta = theta2.clamp_min(SMALL).sqrt();
    let a_exact = theta.sin() / &theta;
    let half_sin = (&theta * 0.5).sin();
    let b_exact = &half_sin * &half_sin * 2.0 / theta2.clamp_min(SMALL);
    let t4 = &theta2 * &theta2;
    let a_taylor = -&theta2 / 6.0 + &t4 / 120.0 + 1.0;
    let b_taylor = -&theta2 / 24.0 + &t4 / 720.0 + 0.5;
    let small = theta2.lt(SMALL);
    let a = a_taylor.where_self(&small, &a_exact);
    let bb = b_taylor.where_self(&small, &b_exact);

    let (x, y, z) = (r.select(1, 0), r.select(1, 1), r.select(1, 2));
    let zero = Tensor::zeros([b], opts);
    let skew = Tensor::stack(&[&zero, &(-&z), &y, &z, &zero, &(-&x), &(-&y), &x, &zero], 1).view([b, 3, 3]);
    let eye = Tensor::eye(3, opts).unsqueeze(0);
    eye + &a * &skew + bb * skew.matmul(&skew)
}

/// \[B,4,4\] pose T * R from \[B,6\] = (axis-angle, translation): rotation first, then translation,
/// i.e. [[R, t], [0, 0, 0, 1]] (monodepth2's `transformation_from_parameters`, as in KBNet).
pub fn pose_from_params(v: &Tensor) -> Tensor {
    let b = v.size()[0];
    let rot = rotation_from_axis_angle(&v.narrow(1, 0, 3));
    let t = v.narrow(1, 3, 3).view([b, 3, 1]);
    let top = Tensor::cat(&[rot, t], 2);
    // [0 0 0 1], the last row of the identity, made on v's device (a host array copied per forward
    // would be a blocking copy on CUDA).
    let bottom = Tensor::eye(4, (v.kind(), v.device())).narrow(0, 3, 1).view([1, 1, 4]).expand([b, 1, 4], false);
    Tensor::cat(&[top, bottom], 1)
}
