//! KBNet's encoder: calibrated back-projection blocks at levels 0-3, plain strided convolutions at level 4.

use tch::{nn, Tensor};

use crate::config::{IntrinsicsScaling, ModelConfig};
use crate::layers::{hw, Activation, Conv, ForwardPath};

/// Intrinsics of a level whose input is `level` (h, w) pixels, from `k` \[B,3,3\] of the full `full`
/// (h, w) image: fx and cx scale by the width ratio, fy and cy by the height ratio (KBNet's
/// `scale_intrinsics`: an element-wise scale [[sx, 1, sx], [1, sy, sy], [1, 1, 1]], so skew is kept).
///
/// The scale is filled in on K's device from two scalars: a host array copied every forward would
/// be a blocking host-to-device copy on CUDA.
pub fn scale_intrinsics(k: &Tensor, full: (i64, i64), level: (i64, i64)) -> Tensor {
    let sx = level.1 as f64 / full.1 as f64;
    let sy = level.0 as f64 / full.0 as f64;
    let scale = Tensor::ones([1, 3, 3], (k.kind(), k.device()));
    for (row, col, s) in [(0, 0, sx), (0, 2, sx), (1, 1, sy), (1, 2, sy)] {
        let _ = scale.narrow(1, row, 1).narrow(2, col, 1).fill_(s);
    }
    k * scale
}

/// K^-1 of pinhole intrinsics K = [fx s cx; 0 fy cy; 0 0 1] \[B,3,3\], in closed form:
/// [1/fx, -s/(fx fy), (s cy - cx fy)/(fx fy); 0, 1/fy, -cy/fy; 0, 0, 1].
///
/// Element-wise operations on K's device, where `Tensor::inverse` would check its factorisation on
/// the host (a read that stalls a GPU at every call). Only fx, s, cx, fy and cy are read: the
/// entries below the diagonal and the last row are taken to be a pinhole camera's. A general K is
/// refused where K enters the project, on the host (`structmdc_features::read_intrinsics`: last
/// row `0 0 1`, no skew, fx, fy > 0, else a typed error), and every K tensor is built from an
/// `Intrinsics { fx, fy, cx, cy }` (`structmdc_infer::k_row_major`, or [`scale_intrinsics`] of
/// one); checking the other entries here would read K back to the host. A caller with another K
/// needs `Tensor::linalg_inv_ex`.
pub fn pinhole_inverse(k: &Tensor) -> Tensor {
    let b = k.size()[0];
    let entry = |row: i64, col: i64| k.select(1, row).select(1, col);
    let (fx, s, cx, fy, cy) = (entry(0, 0), entry(0, 1), entry(0, 2), entry(1, 1), entry(1, 2));
    let fx_fy = &fx * &fy;
    let (zero, one) = (fx.zeros_like(), fx.ones_like());
    #[rustfmt::skip]
    let entries = [
        fx.reciprocal(),      -(&s / &fx_fy),  (&s * &cy - &cx * &fy) / &fx_fy,
        zero.shallow_clone(), fy.reciprocal(), -(&cy / &fy),
        zero.shallow_clone(), zero,            one,
    ];
    Tensor::stack(&entries, 1).view([b, 3, 3])
}

/// C = K^-1 [x, y, 1]^T for every pixel of an (h, w) grid, x in 0..w-1 and y in 0..h-1 (pixel
/// indices, as KBNet's `meshgrid`): [B, 3, h, w]. `k` is a pinhole K ([`pinhole_inverse`]).
pub fn camera_coordinates(k: &Tensor, size: (i64, i64)) -> Tensor {
    let (h, w) = size;
    let b = k.size()[0];
    let opts = (k.kind(), k.device());
    let xs = Tensor::arange(w, opts).view([1, w]).expand([h, w], false);
    let ys = Tensor::arange(h, opts).view([h, 1]).expand([h, w], false);
    let ones = Tensor::ones([h, w], opts);
    let xy1 = Tensor::stack(&[xs, ys, ones], 0).view([1, 3, h * w]);
    pinhole_inverse(k).matmul(&xy1).view([b, 3, h, w])
}

/// One calibrated back-projection block (levels 0-3).
///
/// Inputs: image features I, depth features D, C = K_l^-1 [x, y, 1] at the block's input resolution,
/// previous fused features F (none at level 0). Outputs at half resolution:
/// - conv_image: 3x3/2 on I (the next level's image input);
/// - conv_depth: 3x3/2 on [D, C];
/// - conv_fused: 1x1/2 on [I, xyz, F] with xyz = C * z and z = proj_depth(D) (1x1 to one channel,
///   LeakyReLU: KBNet's `Conv2d` activates every layer).
///
/// Level 3's conv_image output is never read (level 4 takes the fused features, as in KBNet), so that
/// block is built without it (`with_image_branch = false`); KBNet's code constructs and computes it
/// anyway (192 x 384 x 3 x 3 = 663,552 unused parameters with the default filters).
#[derive(Debug)]
pub struct CalibratedBackprojection {
    conv_image: Option<Conv>,
    conv_depth: Conv,
    proj_depth: Conv,
    conv_fused: Conv,
}

/// Outputs of one block.
#[derive(Debug)]
pub struct BlockOutput {
    pub image: Option<Tensor>,
    pub depth: Tensor,
    pub fused: Tensor,
}

impl CalibratedBackprojection {
    /// `c_fused_prev` is 0 at level 0 (no F).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        path: &nn::Path,
        c_image: i64,
        c_depth: i64,
        c_fused_prev: i64,
        out_image: Option<i64>,
        out_depth: i64,
        out_fused: i64,
        act: Activation,
    ) -> Self {
        CalibratedBackprojection {
            conv_image: out_image.map(|o| Conv::new(&(path / "conv_image"), c_image, o, 3, 2, act)),
            conv_depth: Conv::new(&(path / "conv_depth"), c_depth + 3, out_depth, 3, 2, act),
            proj_depth: Conv::new(&(path / "proj_depth"), c_depth, 1, 1, 1, act),
            conv_fused: Conv::new(&(path / "conv_fused"), c_image + 3 + c_fused_prev, out_fused, 1, 2, act),
        }
    }

    pub fn forward(&self, image: &Tensor, depth: &Tensor, coordinates: &Tensor, fused: Option<&Tensor>) -> BlockOutput {
        self.forward_path(image, depth, coordinates, fused, ForwardPath::Fast)
    }

    pub(crate) fn forward_path(
        &self,
        image: &Tensor,
        depth: &Tensor,
        coordinates: &Tensor,
        fused: Option<&Tensor>,
        path: ForwardPath,
    ) -> BlockOutput {
        match path {
            ForwardPath::Reference => self.forward_reference(image, depth, coordinates, fused),
            ForwardPath::Fast => self.forward_fast(image, depth, coordinates, fused),
        }
    }

    /// The fused branch is a 1x1 convolution of stride 2: it reads only the even rows and columns, so
    /// `proj_depth`, the product with C and the concatenation run on those pixels alone (a quarter of
    /// the work and copies); per pixel the arithmetic is the reference's.
    fn forward_fast(&self, image: &Tensor, depth: &Tensor, coordinates: &Tensor, fused: Option<&Tensor>) -> BlockOutput {
        let p = ForwardPath::Fast;
        let conv_image = self.conv_image.as_ref().map(|c| c.forward_path(image, p));
        let conv_depth = self.conv_depth.forward_path(&Tensor::cat(&[depth, coordinates], 1), p);
        let even = |t: &Tensor| t.slice(2, 0, None, 2).slice(3, 0, None, 2);
        let z = self.proj_depth.forward_path(&even(depth), p);
        let xyz = even(coordinates) * z;
        let mut fused_in = vec![even(image), xyz];
        if let Some(f) = fused {
            fused_in.push(even(f));
        }
        let conv_fused = self.conv_fused.forward_1x1_unstrided(&Tensor::cat(&fused_in, 1));
        BlockOutput { image: conv_image, depth: conv_depth, fused: conv_fused }
    }

    /// The straightforward forward, as the authors' layers compute it.
    pub fn forward_reference(&self, image: &Tensor, depth: &Tensor, coordinates: &Tensor, fused: Option<&Tensor>) -> BlockOutput {
        let conv_image = self.conv_image.as_ref().map(|c| c.forward(image));
        let conv_depth = self.conv_depth.forward(&Tensor::cat(&[depth, coordinates], 1));
        let z = self.proj_depth.forward(depth);
        let xyz = coordinates * z;
        let mut fused_in = vec![image.shallow_clone(), xyz];
        if let Some(f) = fused {
            fused_in.push(f.shallow_clone());
        }
        let conv_fused = self.conv_fused.forward(&Tensor::cat(&fused_in, 1));
        BlockOutput { image: conv_image, depth: conv_depth, fused: conv_fused }
    }
}

/// What the encoder produces: skips at 1/2, 1/4, 1/8, 1/16 ([fused, depth]: 64, 128, 256, 512
/// channels by default) and the latent at 1/32 ([image, depth]: 384 + 128).
#[derive(Debug)]
pub struct EncoderOutput {
    pub skips: Vec<Tensor>,
    pub latent: Tensor,
}

/// The encoder's outputs with each skip's two parts (fused, depth) not yet concatenated: the fast
/// decoder concatenates them with its upsampled input in one copy.
#[derive(Debug)]
pub(crate) struct EncoderParts {
    pub skips: Vec<(Tensor, Tensor)>,
    pub latent: Tensor,
}

impl EncoderParts {
    pub(crate) fn into_output(self) -> EncoderOutput {
        EncoderOutput { skips: self.skips.iter().map(|(f, d)| Tensor::cat(&[f, d], 1)).collect(), latent: self.latent }
    }
}

/// The KBNet encoder.
///
/// - stems at full resolution: 3x3 image 3 -> f_img\[0\], 3x3 depth n -> f_dep\[0\];
/// - levels 0-3: calibrated back-projection; level l's image/depth inputs have f_img[l-1] / f_dep[l-1]
///   channels (f\[0\] at level 0: the stems), its previous fused input f_img[l-1] (none at level 0);
///   the fused filters equal the image filters (KBNet: `n_filters_encoder_fused = n_filters_encoder_image`);
/// - level 4: 3x3/2 on the level-3 fused features f_img\[3\] -> f_img\[4\] and on the depth features
///   f_dep\[3\] -> f_dep\[4\].
///
/// Every stride-2 convolution gives ceil(h / 2) rows (3x3 with padding 1 and 1x1 with padding 0 agree),
/// so odd sizes concatenate. Variables: `stem_image`, `stem_depth`, `level{0..3}.{conv_image,
/// conv_depth, proj_depth, conv_fused}`, `level4.{conv_image, conv_depth}`.
#[derive(Debug)]
pub struct KbnetEncoder {
    stem_image: Conv,
    stem_depth: Conv,
    blocks: Vec<CalibratedBackprojection>,
    level4_image: Conv,
    level4_depth: Conv,
    intrinsics_scaling: IntrinsicsScaling,
}

impl KbnetEncoder {
    pub fn new(path: &nn::Path, cfg: &ModelConfig) -> Self {
        let act = Activation::Leaky(cfg.leaky_relu_slope);
        let fi = &cfg.encoder_image_filters;
        let fd = &cfg.encoder_depth_filters;
        let stem_image = Conv::new(&(path / "stem_image"), 3, fi[0], 3, 1, act);
        let stem_depth = Conv::new(&(path / "stem_depth"), cfg.front_end_channels, fd[0], 3, 1, act);
        let blocks = (0..4)
            .map(|l| {
                let (ci, cd, cf) = if l == 0 { (fi[0], fd[0], 0) } else { (fi[l - 1], fd[l - 1], fi[l - 1]) };
                let out_image = if l < 3 { Some(fi[l]) } else { None };
                CalibratedBackprojection::new(&(path / format!("level{l}")), ci, cd, cf, out_image, fd[l], fi[l], act)
            })
            .collect();
        let level4_image = Conv::new(&(path / "level4" / "conv_image"), fi[3], fi[4], 3, 2, act);
        let level4_depth = Conv::new(&(path / "level4" / "conv_depth"), fd[3], fd[4], 3, 2, act);
        KbnetEncoder { stem_image, stem_depth, blocks, level4_image, level4_depth, intrinsics_scaling: cfg.intrinsics_scaling }
    }

    /// `image` \[B,3,H,W\], `depth_features` \[B,n,H,W\] (front-end output), `k` \[B,3,3\] of the full image.
    pub fn encode(&self, image: &Tensor, depth_features: &Tensor, k: &Tensor) -> EncoderOutput {
        self.encode_parts(image, depth_features, k, ForwardPath::Fast).into_output()
    }

    /// [`Self::encode`] on the reference path.
    pub fn encode_reference(&self, image: &Tensor, depth_features: &Tensor, k: &Tensor) -> EncoderOutput {
        self.encode_parts(image, depth_features, k, ForwardPath::Reference).into_output()
    }

    pub(crate) fn encode_parts(&self, image: &Tensor, depth_features: &Tensor, k: &Tensor, path: ForwardPath) -> EncoderParts {
        let full = hw(image);
        let mut img = self.stem_image.forward_path(image, path);
        let mut dep = self.stem_depth.forward_path(depth_features, path);
        let mut fused: Option<Tensor> = None;
        let mut skips = Vec::with_capacity(4);
        let mut half: Option<(i64, i64)> = None;
        for block in &self.blocks {
            let size = hw(&dep);
            let k_l = if size == full {
                k.shallow_clone()
            } else {
                let half = *half.get_or_insert(size);
                let scaled_to = match self.intrinsics_scaling {
                    IntrinsicsScaling::PerLevel => size,
                    IntrinsicsScaling::HalfResolution => half,
                };
                scale_intrinsics(k, full, scaled_to)
            };
            let coords = camera_coordinates(&k_l, size);
            let coords = if path == ForwardPath::Fast { crate::layers::channels_last(&coords) } else { coords };
            let out = block.forward_path(&img, &dep, &coords, fused.as_ref(), path);
            skips.push((out.fused.shallow_clone(), out.depth.shallow_clone()));
            if let Some(next) = out.image {
                img = next;
            }
            dep = out.depth;
            fused = Some(out.fused);
        }
        let fused3 = fused.expect("four back-projection blocks ran");
        let latent = Tensor::cat(&[self.level4_image.forward_path(&fused3, path), self.level4_depth.forward_path(&dep, path)], 1);
        EncoderParts { skips, latent }
    }
}

/// Channel counts the encoder produces for a configuration: (skips at 1/2..1/16, latent at 1/32).
pub fn encoder_channels(cfg: &ModelConfig) -> (Vec<i64>, i64) {
    let fi = &cfg.encoder_image_filters;
    let fd = &cfg.encoder_depth_filters;
    ((0..4).map(|l| fi[l] + fd[l]).collect(), fi[4] + fd[4])
}

/// Rows/columns after `levels` stride-2 convolutions: ceil(n / 2) each time.
pub fn downsampled(n: i64, levels: u32) -> i64 {
    (0..levels).fold(n, |n, _| (n + 1) / 2)
}
