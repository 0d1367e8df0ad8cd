//! Photometric consistency (paper Eq. 6): `w_1 |I - I'| + w_2 (1 - SSIM(I, I')) / 2`.
//!
//! Conventions, chosen to match KBNet's released code (whose weights 0.15 / 0.95 the paper
//! adopts):
//! - `|I - I'|` is the L1 norm of the colour vector, i.e. summed over channels, and so is the
//!   SSIM term; both are then averaged over pixels (per image, then over the batch).
//! - By default every pixel counts, including those whose reprojection left the image (they
//!   compare against border-padded colours), exactly as KBNet does (`validity_map_image0 =
//!   ones`). Passing a mask averages over the masked pixels instead (per image, guarded against
//!   an empty mask, which then contributes 0).
//! - SSIM's border is a choice ([`SsimBorder`]): the authors' code (KBNet's and Struct-MDC's) pools
//!   3x3 windows without padding and resizes the (H-2)x(W-2) dissimilarity map back to H x W with
//!   nearest neighbour ([`SsimBorder::Valid`], the default of [`crate::LossConfig`], so imported
//!   weights see their own loss); [`SsimBorder::Reflect`] pools reflection-padded inputs
//!   (Monodepth2 style), which gives every pixel its own window. They differ only near the border.

use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::error::{check_bchw, check_like, LossError, Result};

/// SSIM stabilising constant `C1 = 0.01^2` (for images in [0, 1]).
pub const SSIM_C1: f64 = 0.01 * 0.01;
/// SSIM stabilising constant `C2 = 0.03^2` (for images in [0, 1]).
pub const SSIM_C2: f64 = 0.03 * 0.03;

fn check_pair(x: &Tensor, y: &Tensor) -> Result<(i64, i64, i64, i64)> {
    let size = x.size();
    let (b, c, h, w) = match size.as_slice() {
        &[b, c, h, w] if c >= 1 => (b, c, h, w),
        _ => return Err(LossError::Shape { name: "x", expected: "[B,C,H,W]".into(), got: size }),
    };
    if h < 2 || w < 2 {
        return Err(LossError::TooSmall { name: "x", height: h, width: w });
    }
    if y.size() != x.size() {
        return Err(LossError::Shape { name: "y", expected: format!("{:?}", x.size()), got: y.size() });
    }
    check_like(y, "y", x)?;
    Ok((b, c, h, w))
}

fn avg_pool3(t: &Tensor) -> Tensor {
    t.avg_pool2d([3, 3], [1, 1], [0, 0], false, true, None::<i64>)
}

/// Where SSIM's 3x3 windows come from at the image border.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SsimBorder {
    /// Windows inside the image only; the (H-2)x(W-2) map of `(1 - SSIM) / 2` is resized to H x W by
    /// nearest neighbour (the authors' `structural_consistency_loss_func`).
    #[default]
    Valid,
    /// Windows over the reflection-padded images: a map of the input's size.
    Reflect,
}

/// Per-pixel, per-channel SSIM map `[B, C, H, W]` of two images `[B, C, H, W]` (values in
/// [-1, 1]; exactly 1 where `x == y`). Local statistics over 3x3 windows of the
/// reflection-padded images; `C1 = 0.01^2`, `C2 = 0.03^2`.
pub fn ssim(x: &Tensor, y: &Tensor) -> Result<Tensor> {
    check_pair(x, y)?;
    Ok(ssim_of_windows(&x.reflection_pad2d([1, 1, 1, 1]), &y.reflection_pad2d([1, 1, 1, 1])))
}

/// The structural dissimilarity `clamp((1 - SSIM) / 2, 0, 1)` per pixel and channel, `[B, C, H, W]`,
/// with the windows `border` asks for.
pub fn dssim(x: &Tensor, y: &Tensor, border: SsimBorder) -> Result<Tensor> {
    let (_, _, h, w) = check_pair(x, y)?;
    let to_dssim = |s: Tensor| ((-s + 1.0) * 0.5).clamp(0.0, 1.0);
    Ok(match border {
        SsimBorder::Reflect => to_dssim(ssim(x, y)?),
        SsimBorder::Valid if h >= 3 && w >= 3 => to_dssim(ssim_of_windows(x, y)).upsample_nearest2d([h, w], None, None),
        // No full window fits: fall back to padded windows rather than an empty map.
        SsimBorder::Valid => to_dssim(ssim(x, y)?),
    })
}

/// SSIM of every full 3x3 window of `xp` and `yp` (already padded where wanted).
fn ssim_of_windows(xp: &Tensor, yp: &Tensor) -> Tensor {
    let mu_x = avg_pool3(xp);
    let mu_y = avg_pool3(yp);
    let mu_xy = &mu_x * &mu_y;
    let mu_xx = &mu_x * &mu_x;
    let mu_yy = &mu_y * &mu_y;
    let sigma_x = avg_pool3(&(xp * xp)) - &mu_xx;
    let sigma_y = avg_pool3(&(yp * yp)) - &mu_yy;
    let sigma_xy = avg_pool3(&(xp * yp)) - &mu_xy;
    let numer = (mu_xy * 2.0 + SSIM_C1) * (sigma_xy * 2.0 + SSIM_C2);
    let denom = (mu_xx + mu_yy + SSIM_C1) * (sigma_x + sigma_y + SSIM_C2);
    numer / denom
}

/// Mean over pixels of a per-pixel map `[B, 1, H, W]`, per image then over the batch; with a
/// mask `[B, 1, H, W]`, a weighted mean per image (an all-zero mask gives 0 for that image).
pub(crate) fn image_mean(map: &Tensor, mask: Option<&Tensor>) -> Tensor {
    match mask {
        None => map.mean(map.kind()),
        Some(m) => {
            let num = (map * m).sum_dim_intlist(&[1i64, 2, 3][..], false, map.kind());
            let den = m.sum_dim_intlist(&[1i64, 2, 3][..], false, map.kind()).clamp_min(1.0);
            (num / den).mean(map.kind())
        }
    }
}

/// The two photometric parts for one neighbour frame, as scalar tensors:
/// `(color, structure)` with `color = mean_x sum_c |I - I'|` and
/// `structure = mean_x sum_c clamp((1 - SSIM) / 2, 0, 1)`.
/// `mask` (`[B, 1, H, W]`, e.g. `valid` from [`crate::warp`]) restricts the mean; `None`
/// averages over all pixels (KBNet). `border` picks SSIM's windows at the image border.
pub fn photometric_parts(target: &Tensor, warped: &Tensor, mask: Option<&Tensor>, border: SsimBorder) -> Result<(Tensor, Tensor)> {
    let (b, _, h, w) = check_pair(target, warped)?;
    if let Some(m) = mask {
        crate::error::check_shape(m, "mask", &[b, 1, h, w])?;
        check_like(m, "mask", target)?;
    }
    let kind = target.kind();
    let l1 = (target - warped).abs().sum_dim_intlist(&[1i64][..], true, kind);
    let structure = dssim(warped, target, border)?.sum_dim_intlist(&[1i64][..], true, kind);
    Ok((image_mean(&l1, mask), image_mean(&structure, mask)))
}

/// Photometric loss of one neighbour frame: `w_1 * color + w_2 * structure` (see
/// [`photometric_parts`]), a scalar tensor.
pub fn photometric_loss(target: &Tensor, warped: &Tensor, mask: Option<&Tensor>, border: SsimBorder, w_1: f64, w_2: f64) -> Result<Tensor> {
    let (color, structure) = photometric_parts(target, warped, mask, border)?;
    Ok(color * w_1 + structure * w_2)
}

/// Edge-aware smoothness (paper Eq. 8, KBNet's code): `mean(exp(-|dI/dx|) |dz/dx|) +
/// mean(exp(-|dI/dy|) |dz/dy|)` with forward differences, the image gradient averaged over
/// channels, each direction averaged over its own `(H x (W-1))` or `((H-1) x W)` positions.
/// `depth` `[B, 1, H, W]`, `image` `[B, C, H, W]`; a scalar tensor.
pub fn smoothness_loss(depth: &Tensor, image: &Tensor) -> Result<Tensor> {
    let (b, h, w) = check_bchw(depth, "depth", 1)?;
    let size = image.size();
    match size.as_slice() {
        &[bi, c, hi, wi] if bi == b && c >= 1 && hi == h && wi == w => {}
        _ => return Err(LossError::Shape { name: "image", expected: format!("[{b},C,{h},{w}]"), got: size }),
    }
    check_like(image, "image", depth)?;
    let kind = depth.kind();
    let dx = |t: &Tensor| t.narrow(3, 0, w - 1) - t.narrow(3, 1, w - 1);
    let dy = |t: &Tensor| t.narrow(2, 0, h - 1) - t.narrow(2, 1, h - 1);
    let weight_x = (-dx(image).abs().mean_dim(&[1i64][..], true, kind)).exp();
    let weight_y = (-dy(image).abs().mean_dim(&[1i64][..], true, kind)).exp();
    let smooth_x = (weight_x * dx(depth).abs()).mean(kind);
    let smooth_y = (weight_y * dy(depth).abs()).mean(kind);
    Ok(smooth_x + smooth_y)
}
