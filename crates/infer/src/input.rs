//! [`InferenceInput`]: a whole frame as a network takes it, from features or from precomputed
//! depth maps, and its prediction.

use structmdc_features::{DepthMap, FrameFeatures, Intrinsics, Mask, RgbImage};
use structmdc_models::{DepthCompletionModel, ModelError, Variant};
use tch::{Device, Tensor};

use crate::error::{InferError, Result};
use crate::frame::{crop_map, frame_inputs, image_chw, k_row_major, Crop};
use crate::spec::InputSpec;

/// A whole frame as the network takes it (no crop, no augmentation): what validation, evaluation
/// and `structmdc complete` feed. Arrays are `[3, h, w]` and `[1, h, w]` row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct InferenceInput {
    pub width: u32,
    pub height: u32,
    pub image: Vec<f32>,
    pub input_depth: Vec<f32>,
    pub input_validity: Vec<f32>,
    /// Row-major 3x3 K.
    pub k: [f32; 9],
    /// The outlier filter applied to the validity before a pool variant's forward (see
    /// [`InputSpec::validity_filter`]).
    pub validity_filter: Option<(i64, f64)>,
}

/// The network input of a whole frame for `spec`'s variant, computed from its features.
pub fn inference_input(img: &RgbImage, ff: &FrameFeatures, k: &Intrinsics, spec: &InputSpec) -> Result<InferenceInput> {
    let (w, h) = img.dimensions();
    let budgeted = spec.budgeted(ff);
    let inputs = frame_inputs(&budgeted, &budgeted, spec)?;
    let full = Crop::full(w, h);
    let mut image = Vec::new();
    image_chw(img, &full, &mut image);
    Ok(InferenceInput {
        width: w,
        height: h,
        image,
        input_depth: inputs.input_depth.data,
        input_validity: inputs.input_validity.data.iter().map(|&b| b as u8 as f32).collect(),
        k: k_row_major(k),
        validity_filter: spec.validity_filter,
    })
}

/// Precomputed depth inputs of a frame, as the authors' processed data holds them.
#[derive(Debug, Clone, Copy)]
pub enum PrecomputedDepth<'a> {
    /// Mesh depth (P+L+M, P+L+M+R); the validity map is optional (Struct-MDC reads none; P+L+M
    /// takes the mesh mask `z > 0` when none is given).
    Mesh { depth: &'a DepthMap, validity: Option<&'a Mask> },
    /// Sparse depth and its validity map (P, P+L: KBNet's inputs).
    Sparse { depth: &'a DepthMap, validity: &'a Mask },
}

/// The network input of a whole frame from precomputed depth maps (`structmdc complete
/// --mesh-depth` / `--sparse-depth`): the authors' processed data runs unchanged. Errors if the
/// maps do not fit the variant or the image size.
pub fn inference_input_from_maps(img: &RgbImage, maps: PrecomputedDepth<'_>, k: &Intrinsics, variant: Variant) -> Result<InferenceInput> {
    let (w, h) = img.dimensions();
    let bad = |m: String| InferError::Input(m);
    let (depth, validity) = match maps {
        PrecomputedDepth::Mesh { depth, validity } => {
            if !variant.uses_mesh_depth() {
                return Err(bad(format!("a {variant} network takes sparse depth and a validity map, not mesh depth")));
            }
            let v: Vec<f32> = match validity {
                Some(m) => m.data.iter().map(|&b| b as u8 as f32).collect(),
                None => depth.data.iter().map(|&z| (z > 0.0) as u8 as f32).collect(),
            };
            (depth, v)
        }
        PrecomputedDepth::Sparse { depth, validity } => {
            if variant.uses_mesh_depth() {
                return Err(bad(format!("a {variant} network takes mesh depth, not sparse depth")));
            }
            (depth, validity.data.iter().map(|&b| b as u8 as f32).collect())
        }
    };
    if (depth.width, depth.height) != (w, h) || validity.len() != (w * h) as usize {
        return Err(bad(format!("the depth input is {}x{}, the image {w}x{h}", depth.width, depth.height)));
    }
    let mut image = Vec::new();
    image_chw(img, &Crop::full(w, h), &mut image);
    // KBNet's inference filters the validity of precomputed sparse depth too.
    let validity_filter = InputSpec::for_variant(variant).validity_filter;
    Ok(InferenceInput {
        width: w,
        height: h,
        image,
        input_depth: depth.data.clone(),
        input_validity: validity,
        k: k_row_major(k),
        validity_filter,
    })
}

impl InferenceInput {
    /// The centre of the frame without `margin` pixels on each side, K shifted to it (the authors'
    /// `cropped_margin`).
    pub fn cropped(&self, margin: u32) -> InferenceInput {
        if margin == 0 {
            return self.clone();
        }
        let crop = Crop { left: margin, top: margin, width: self.width - 2 * margin, height: self.height - 2 * margin };
        let plane = (self.width * self.height) as usize;
        let (mut image, mut depth, mut validity) = (Vec::new(), Vec::new(), Vec::new());
        for c in 0..3 {
            crop_map(&self.image[c * plane..(c + 1) * plane], self.width, &crop, |v| v, &mut image);
        }
        crop_map(&self.input_depth, self.width, &crop, |v| v, &mut depth);
        crop_map(&self.input_validity, self.width, &crop, |v| v, &mut validity);
        let mut k = self.k;
        k[2] -= margin as f32;
        k[5] -= margin as f32;
        InferenceInput {
            width: crop.width,
            height: crop.height,
            image,
            input_depth: depth,
            input_validity: validity,
            k,
            validity_filter: self.validity_filter,
        }
    }

    /// The network's inputs as a batch of one on `device`: image `[1, 3, H, W]`, input depth and
    /// validity `[1, 1, H, W]`, K `[1, 3, 3]` (the validity before [`Self::validity_filter`]).
    pub fn tensors(&self, device: Device) -> [Tensor; 4] {
        let (h, w) = (self.height as i64, self.width as i64);
        let map = |v: &[f32], c: i64| Tensor::from_slice(v).view([1, c, h, w]).to_device(device);
        [
            map(&self.image, 3),
            map(&self.input_depth, 1),
            map(&self.input_validity, 1),
            Tensor::from_slice(&self.k).view([1, 3, 3]).to_device(device),
        ]
    }

    /// Dense depth `[h * w]` (metres) from `model`, batch 1, without gradients. The copy back to
    /// the CPU waits for the device, so timing this call times the whole forward.
    pub fn predict(&self, model: &DepthCompletionModel, device: Device) -> std::result::Result<Vec<f32>, ModelError> {
        let pred = tch::no_grad(|| {
            // The network's own kind (float64 when training runs in double precision).
            let [image, depth, valid, k] = self.tensors(device).map(|t| t.to_kind(model.kind()));
            let valid = match self.validity_filter {
                Some((kernel, threshold)) if !model.variant().uses_mdr() => {
                    structmdc_losses::remove_outliers(&depth, &valid, kernel, threshold)
                        .map(|(_, v)| v)
                        .map_err(|e| ModelError::InvalidConfig(format!("validity filter: {e}")))?
                }
                _ => valid,
            };
            model.try_forward(&image, &depth, &valid, &k)
        })?;
        Ok(Vec::<f32>::try_from(pred.flatten(0, -1).to_device(Device::Cpu).to_kind(tch::Kind::Float))?)
    }

    /// The network's prediction for the centre of the frame without `margin` pixels on each side
    /// ([`Self::cropped`]), pasted into a full-size map (0 in the margin), as the authors evaluate.
    pub fn predict_centre(&self, margin: u32, model: &DepthCompletionModel, device: Device) -> std::result::Result<Vec<f32>, ModelError> {
        if margin == 0 {
            return self.predict(model, device);
        }
        if 2 * margin + structmdc_models::MIN_INPUT_SIZE as u32 > self.width.min(self.height) {
            return Err(ModelError::InvalidConfig(format!(
                "crop margin {margin} leaves too little of a {}x{} frame",
                self.width, self.height
            )));
        }
        let inner = self.cropped(margin);
        let pred = inner.predict(model, device)?;
        let mut full = vec![0.0f32; (self.width * self.height) as usize];
        for y in 0..inner.height {
            let src = (y * inner.width) as usize;
            let dst = ((y + margin) * self.width + margin) as usize;
            full[dst..dst + inner.width as usize].copy_from_slice(&pred[src..src + inner.width as usize]);
        }
        Ok(full)
    }
}

/// Ground truth without `margin` pixels on every side (set to 0, so not scored): the pixels
/// [`InferenceInput::predict_centre`] predicts, for evaluation's and validation's centre crop.
pub fn centre_ground_truth(mut gt: DepthMap, margin: u32) -> DepthMap {
    if margin == 0 {
        return gt;
    }
    let (w, h) = (gt.width, gt.height);
    for y in 0..h {
        for x in 0..w {
            if x < margin || y < margin || x >= w.saturating_sub(margin) || y >= h.saturating_sub(margin) {
                gt.data[(y * w + x) as usize] = 0.0;
            }
        }
    }
    gt
}
