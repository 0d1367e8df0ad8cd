//! The full unsupervised objective (paper Eq. 5): `L = w_p l_p + w_s l_s + w_l l_l`.

use serde::{Deserialize, Serialize};
use structmdc_models::host::read_scalars;
use tch::{Kind, Tensor};

use crate::error::{check_bchw, check_like, check_shape, LossError, Result};
use crate::geometry::warp;
use crate::photometric::{photometric_parts, smoothness_loss, SsimBorder};
use crate::sparse::{remove_outliers, sparse_depth_loss};

/// Loss weights. `Default` is the paper's (Sec. IV): `w_p 1.0, w_s 0.6, w_l 0.04, w_1 0.15,
/// w_2 0.95` (KBNet's defaults); [`LossWeights::released`] is the authors' released VOID / NYUv2
/// training scripts' (`w_s 2.0, w_l 2.0`, the rest as the paper).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossWeights {
    /// Photometric consistency `l_p`.
    pub w_p: f64,
    /// Sparse (feature) depth consistency `l_s`.
    pub w_s: f64,
    /// Local (edge-aware) smoothness `l_l`.
    pub w_l: f64,
    /// L1 colour part of `l_p`.
    pub w_1: f64,
    /// SSIM part of `l_p`.
    pub w_2: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self::paper()
    }
}

impl LossWeights {
    /// The paper's weights (also `Default`).
    pub fn paper() -> Self {
        Self { w_p: 1.0, w_s: 0.6, w_l: 0.04, w_1: 0.15, w_2: 0.95 }
    }

    /// The authors' released VOID / NYUv2 weights: `w_s 2.0`, `w_l 2.0`, the rest as the paper.
    pub fn released() -> Self {
        Self { w_s: 2.0, w_l: 2.0, ..Self::paper() }
    }

    fn validate(&self) -> Result<()> {
        for (name, v) in [("w_p", self.w_p), ("w_s", self.w_s), ("w_l", self.w_l), ("w_1", self.w_1), ("w_2", self.w_2)] {
            if !v.is_finite() || v < 0.0 {
                return Err(LossError::Config(format!("weight {name} must be finite and >= 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// Everything that shapes the loss: the weights plus the choices the paper leaves open.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossConfig {
    /// Term weights.
    pub weights: LossWeights,
    /// Outlier-removal window (odd; 1 disables). KBNet: 7.
    pub outlier_kernel_size: i64,
    /// Outlier-removal threshold in metres above the window minimum. KBNet: 1.5.
    pub outlier_threshold_m: f64,
    /// Average the photometric term over `valid` reprojections only (`false`, KBNet and the
    /// default: over all pixels, border-padded samples included).
    pub mask_photometric: bool,
    /// SSIM's windows at the image border: `valid` (the authors' code, default) or `reflect`.
    pub ssim_border: SsimBorder,
}

impl Default for LossConfig {
    fn default() -> Self {
        Self::paper()
    }
}

impl LossConfig {
    /// Paper weights, 7x7 / 1.5 m outlier removal, photometric over all pixels, SSIM as the authors'.
    pub fn paper() -> Self {
        Self {
            weights: LossWeights::paper(),
            outlier_kernel_size: 7,
            outlier_threshold_m: 1.5,
            mask_photometric: false,
            ssim_border: SsimBorder::Valid,
        }
    }

    /// As [`LossConfig::paper`] with [`LossWeights::released`].
    pub fn released() -> Self {
        Self { weights: LossWeights::released(), ..Self::paper() }
    }
}

/// One neighbour frame t' (t-k or t+k) of the target frame t.
#[derive(Debug, Clone, Copy)]
pub struct Neighbour<'a> {
    /// `I_{t'}` `[B, 3, H, W]`, values in [0, 1].
    pub image: &'a Tensor,
    /// `[B, 4, 4]`, taking points of the target camera frame (t) to this frame's camera (t').
    pub pose_target_to_source: &'a Tensor,
}

/// Inputs of [`total_loss`]. All tensors share kind (f32 or f64) and device.
#[derive(Debug, Clone, Copy)]
pub struct LossInputs<'a> {
    /// `I_t` `[B, 3, H, W]`, values in [0, 1].
    pub image: &'a Tensor,
    /// Predicted depth `z_d` `[B, 1, H, W]`, metres (the tensor gradients flow into).
    pub depth: &'a Tensor,
    /// Feature depth `z_f` `[B, 1, H, W]`, metres, 0 where there is no feature.
    pub sparse_depth: &'a Tensor,
    /// Feature validity `[B, 1, H, W]` (1 / 0); `None` means `sparse_depth > 0`.
    pub validity: Option<&'a Tensor>,
    /// `K` `[B, 3, 3]`, the same for all frames.
    pub intrinsics: &'a Tensor,
    /// The neighbour frames whose photometric terms are summed (usually two).
    pub neighbours: &'a [Neighbour<'a>],
}

/// The loss and each of its terms, as tensors on the loss's device: nothing is read back to the
/// host until [`LossTerms::to_host`] reads them all at once (on a GPU every read waits for the work
/// queued before it).
#[derive(Debug)]
pub struct LossTerms {
    /// `w_p l_p + w_s l_s + w_l l_l`, a scalar tensor to call `backward()` on.
    pub total: Tensor,
    /// `l_p = sum over neighbours of (w_1 color + w_2 structure)` (0-d, like every term below).
    pub photometric: Tensor,
    /// `sum over neighbours of mean sum_c |I - I'|` (unweighted).
    pub color: Tensor,
    /// `sum over neighbours of mean sum_c (1 - SSIM) / 2` (unweighted).
    pub structure: Tensor,
    /// `l_s`, the sparse depth L1 after outlier removal.
    pub sparse: Tensor,
    /// `l_l`, the edge-aware smoothness.
    pub smoothness: Tensor,
    /// Feature pixels used by `l_s` (after outlier removal), over the batch (a float64 count).
    pub feature_pixels: Tensor,
    /// Feature pixels dropped as outliers, over the batch (a float64 count).
    pub outliers_removed: Tensor,
    /// Fraction of target pixels whose reprojection is valid, averaged over neighbours (1.0 when
    /// there are none; float64).
    pub valid_fraction: Tensor,
    /// The reconstructed target images `I_{t'->t}`, one per neighbour, detached (for logging).
    pub warped: Vec<Tensor>,
}

/// The values of [`LossTerms`] in host memory, field by field (see there for each).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossValues {
    /// `w_p l_p + w_s l_s + w_l l_l`.
    pub total: f64,
    /// `l_p`.
    pub photometric: f64,
    /// The colour L1 part of `l_p` (unweighted).
    pub color: f64,
    /// The SSIM part of `l_p` (unweighted).
    pub structure: f64,
    /// `l_s`.
    pub sparse: f64,
    /// `l_l`.
    pub smoothness: f64,
    /// Feature pixels used by `l_s`.
    pub feature_pixels: i64,
    /// Feature pixels dropped as outliers.
    pub outliers_removed: i64,
    /// Fraction of valid reprojections.
    pub valid_fraction: f64,
}

impl LossTerms {
    /// Every term in host memory, in one device-to-host read (`structmdc_models::host::read_scalars`:
    /// each value is the one its own `double_value` would give).
    pub fn to_host(&self) -> Result<LossValues> {
        let [total, photometric, color, structure, sparse, smoothness, feature_pixels, outliers_removed, valid_fraction] = read_scalars([
            &self.total,
            &self.photometric,
            &self.color,
            &self.structure,
            &self.sparse,
            &self.smoothness,
            &self.feature_pixels,
            &self.outliers_removed,
            &self.valid_fraction,
        ])?;
        Ok(LossValues {
            total,
            photometric,
            color,
            structure,
            sparse,
            smoothness,
            // Sums of 0 / 1 in float64: integers, exact below 2^53.
            feature_pixels: feature_pixels.round() as i64,
            outliers_removed: outliers_removed.round() as i64,
            valid_fraction,
        })
    }
}

/// Computes the full objective for one batch. Errors on mismatched shapes, kinds or devices, an
/// image smaller than 2x2, or invalid config values; never panics on such input. Reads nothing
/// back from the device.
pub fn total_loss(inputs: &LossInputs<'_>, config: &LossConfig) -> Result<LossTerms> {
    config.weights.validate()?;
    let w = &config.weights;
    let depth = inputs.depth;
    let (b, h, wd) = check_bchw(depth, "depth", 1)?;
    if !depth.is_floating_point() {
        return Err(LossError::Kind { name: "depth", expected: Kind::Float, got: depth.kind() });
    }
    check_shape(inputs.image, "image", &[b, 3, h, wd])?;
    check_like(inputs.image, "image", depth)?;
    check_shape(inputs.sparse_depth, "sparse_depth", &[b, 1, h, wd])?;
    check_like(inputs.sparse_depth, "sparse_depth", depth)?;
    for n in inputs.neighbours {
        check_shape(n.image, "neighbour image", &[b, 3, h, wd])?;
    }
    let validity = match inputs.validity {
        Some(v) => {
            check_shape(v, "validity", &[b, 1, h, wd])?;
            check_like(v, "validity", depth)?;
            v.shallow_clone()
        }
        None => tch::no_grad(|| inputs.sparse_depth.gt(0.0).to_kind(depth.kind())),
    };

    // Photometric consistency, summed over the neighbour frames.
    let photometric = neighbour_photometric(inputs.image, depth, inputs.neighbours, inputs.intrinsics, None, config)?;

    // Sparse depth consistency after outlier removal.
    let (clean_sparse, clean_validity) =
        remove_outliers(inputs.sparse_depth, &validity, config.outlier_kernel_size, config.outlier_threshold_m)?;
    let sparse = sparse_depth_loss(depth, &clean_sparse, &clean_validity)?;
    let (kept, before) = tch::no_grad(|| (clean_validity.sum(Kind::Double), validity.gt(0.0).sum(Kind::Double)));

    let smoothness = smoothness_loss(depth, inputs.image)?;

    let total = &photometric.weighted * w.w_p + &sparse * w.w_s + &smoothness * w.w_l;
    Ok(LossTerms {
        total,
        photometric: photometric.weighted.detach(),
        color: photometric.color.detach(),
        structure: photometric.structure.detach(),
        sparse: sparse.detach(),
        smoothness: smoothness.detach(),
        outliers_removed: &before - &kept,
        feature_pixels: kept,
        valid_fraction: photometric.valid_fraction,
        warped: photometric.warped,
    })
}

/// The photometric term `l_p` of [`neighbour_photometric`] and its parts.
#[derive(Debug)]
pub struct NeighbourPhotometric {
    /// `w_1 color + w_2 structure`, a scalar tensor (gradients flow into depth and poses).
    pub weighted: Tensor,
    /// `sum over neighbours of mean sum_c |I - I'|`.
    pub color: Tensor,
    /// `sum over neighbours of mean sum_c (1 - SSIM) / 2`.
    pub structure: Tensor,
    /// Fraction of target pixels whose reprojection is valid, averaged over neighbours (1.0 when
    /// there are none): a 0-d float64 tensor.
    pub valid_fraction: Tensor,
    /// The reconstructed target images `I_{t'->t}`, one per neighbour, detached.
    pub warped: Vec<Tensor>,
}

/// The photometric term summed over the neighbour frames: each neighbour's image warped into the
/// target with `depth` and its pose, compared with `image` by [`photometric_parts`]. The mean runs
/// over `region` (`[B, 1, H, W]` 1 / 0, e.g. the pixels with mesh depth or with ground truth; `None`:
/// all pixels), intersected with the valid reprojections when `config.mask_photometric`. The one
/// place the sum over neighbours is written: the training loss, the pose warm-up and the
/// diagnostics all call it.
pub fn neighbour_photometric(
    image: &Tensor,
    depth: &Tensor,
    neighbours: &[Neighbour<'_>],
    intrinsics: &Tensor,
    region: Option<&Tensor>,
    config: &LossConfig,
) -> Result<NeighbourPhotometric> {
    let w = &config.weights;
    let zero = || Tensor::zeros([], (depth.kind(), depth.device()));
    let (mut color, mut structure) = (zero(), zero());
    let mut warped_images = Vec::with_capacity(neighbours.len());
    // Summed in float64 on the device, as the host summed the per-neighbour means before.
    let mut valid_sum = Tensor::zeros([], (Kind::Double, depth.device()));
    for n in neighbours {
        let (warped, valid) = warp(n.image, depth, n.pose_target_to_source, intrinsics)?;
        valid_sum += valid.mean(valid.kind()).to_kind(Kind::Double);
        let mask = match (region, config.mask_photometric) {
            (Some(r), true) => Some(r * &valid),
            (Some(r), false) => Some(r.shallow_clone()),
            (None, true) => Some(valid),
            (None, false) => None,
        };
        let (c, s) = photometric_parts(image, &warped, mask.as_ref(), config.ssim_border)?;
        color += c;
        structure += s;
        warped_images.push(warped.detach());
    }
    let weighted = &color * w.w_1 + &structure * w.w_2;
    let n = neighbours.len();
    Ok(NeighbourPhotometric {
        weighted,
        color,
        structure,
        valid_fraction: if n == 0 { valid_sum.ones_like() } else { valid_sum / n as f64 },
        warped: warped_images,
    })
}
