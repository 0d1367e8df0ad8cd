//! Sparse depth consistency (paper Eq. 7): L1 between the predicted depth and the point and line
//! feature depth at the valid feature pixels, after KBNet's outlier removal.
//!
//! Outlier removal (KBNet's `OutlierRemoval`, kernel 7, threshold 1.5 m): a feature pixel is
//! dropped when it lies more than `threshold` metres behind the nearest feature pixel of its
//! `k x k` window, i.e. kept where `z - minpool_k(z over valid pixels) <= threshold`. Feature
//! depth from SLAM at occlusion boundaries often "sees through" the foreground; those points sit
//! far behind their neighbours. The mask depends on input data only, so it carries no gradient.

use tch::{Kind, Tensor};

use crate::error::{check_bchw, check_like, check_shape, LossError, Result};
use crate::photometric::image_mean;

/// Outlier removal: returns `(clean_sparse_depth, clean_validity)`, both `[B, 1, H, W]`, where
/// `clean_validity = validity * [z - minpool_k(z) <= threshold]` (window min over valid pixels,
/// the window clipped at the image border) and `clean_sparse_depth = z * clean_validity`.
/// `validity` is 1 at feature pixels, 0 elsewhere. `kernel_size` must be odd and >= 1
/// (1 disables the removal), `threshold_m` >= 0 (infinity disables it).
pub fn remove_outliers(sparse_depth: &Tensor, validity: &Tensor, kernel_size: i64, threshold_m: f64) -> Result<(Tensor, Tensor)> {
    let (b, h, w) = check_bchw(sparse_depth, "sparse_depth", 1)?;
    check_shape(validity, "validity", &[b, 1, h, w])?;
    check_like(validity, "validity", sparse_depth)?;
    if kernel_size < 1 || kernel_size % 2 == 0 {
        return Err(LossError::Config(format!("outlier kernel size must be odd and >= 1, got {kernel_size}")));
    }
    if threshold_m.is_nan() || threshold_m < 0.0 {
        return Err(LossError::Config(format!("outlier threshold must be >= 0 m, got {threshold_m}")));
    }
    Ok(tch::no_grad(|| {
        let z = sparse_depth.detach();
        let valid = validity.detach().gt(0.0);
        // Invalid pixels must never be a window's minimum: give them the kind's largest value, at
        // or beyond any real depth (a constant, where a bound from the data would be read from the
        // device, stalling a GPU).
        let filled = z.where_self(&valid, &z.full_like(largest_finite(z.kind())));
        // min-pool as -maxpool(-x); max_pool2d pads with -inf, so the border never wins.
        let pad = kernel_size / 2;
        let window_min = -(-filled).max_pool2d([kernel_size, kernel_size], [1, 1], [pad, pad], [1, 1], false);
        let keep = (&z - window_min).le(threshold_m).logical_and(&valid).to_kind(z.kind());
        (&z * &keep, keep)
    }))
}

/// The largest finite value of a floating-point kind (infinity for any other kind, which
/// [`remove_outliers`] never sees: its inputs are checked to be floating point).
fn largest_finite(kind: Kind) -> f64 {
    match kind {
        Kind::Double => f64::MAX,
        Kind::Float => f32::MAX as f64,
        Kind::Half => 65504.0,
        Kind::BFloat16 => 3.389_531_389_251_535_5e38,
        _ => f64::INFINITY,
    }
}

/// Sparse depth loss: `sum_x v(x) |z_d(x) - z_f(x)| / max(sum_x v(x), 1)` per image, averaged
/// over the batch (KBNet's normalisation; an image without feature pixels contributes 0).
/// `depth`, `sparse_depth`, `validity` are `[B, 1, H, W]`; a scalar tensor.
pub fn sparse_depth_loss(depth: &Tensor, sparse_depth: &Tensor, validity: &Tensor) -> Result<Tensor> {
    let (b, h, w) = check_bchw(depth, "depth", 1)?;
    check_shape(sparse_depth, "sparse_depth", &[b, 1, h, w])?;
    check_like(sparse_depth, "sparse_depth", depth)?;
    check_shape(validity, "validity", &[b, 1, h, w])?;
    check_like(validity, "validity", depth)?;
    let residual = (depth - sparse_depth).abs();
    Ok(image_mean(&residual, Some(&validity.detach())))
}
