//! The network input of a frame computed from its features ([`frame_inputs`]), and the array
//! layout the networks take (`[3, h, w]` images, row-major maps, row-major K).

use structmdc_features::{DepthMap, FrameFeatures, Intrinsics, Mask, RgbImage};
use structmdc_mesh::build_mesh;
use structmdc_models::Variant;
use structmdc_raster::{rasterize, sparse_depth, SparseOptions};
use tch::Tensor;

use crate::error::Result;
use crate::spec::InputSpec;

/// The validity the network takes: for the pool variants, the outlier-filtered validity of its
/// depth input (KBNet's `filtered_validity_map`); MDR reads none, so it is passed unchanged.
pub fn network_validity(spec: &InputSpec, depth: &Tensor, validity: &Tensor) -> std::result::Result<Tensor, structmdc_losses::LossError> {
    match spec.validity_filter {
        Some((kernel, threshold)) if !spec.variant.uses_mdr() => {
            Ok(structmdc_losses::remove_outliers(depth, validity, kernel, threshold)?.1)
        }
        _ => Ok(validity.shallow_clone()),
    }
}

/// Full-image network input `(depth, validity)` and sparse-loss target `(depth, validity)`.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameInputs {
    pub input_depth: DepthMap,
    pub input_validity: Mask,
    pub sparse_depth: DepthMap,
    pub sparse_validity: Mask,
}

/// Computes the variant's network input from `input` (the budgeted features, minus those the
/// augmentation removed): sparse depth of the points (P), of points and line pixels (P+L), or the
/// structural sketch's mesh depth and mask (P+L+M, P+L+M+R), the mesh built from the remaining
/// features. The sparse-loss target comes from `target`, the budgeted features before removal (the
/// authors remove features from the input only): P supervises its points, the others points and
/// line pixels.
pub fn frame_inputs(target: &FrameFeatures, input: &FrameFeatures, spec: &InputSpec) -> Result<FrameInputs> {
    let lines = spec.variant.uses_lines();
    let (sparse, sparse_valid) = sparse_depth(target, SparseOptions { lines, validation: spec.mesh });
    let (input_depth, input_validity) = match spec.variant {
        Variant::P | Variant::PL if std::ptr::eq(target, input) => (sparse.clone(), sparse_valid.clone()),
        Variant::P | Variant::PL => sparse_depth(input, SparseOptions { lines, validation: spec.mesh }),
        Variant::PLM | Variant::PLMR => {
            let mesh = build_mesh(input, &spec.mesh)?;
            let md = rasterize(&mesh, input.width, input.height, spec.fill_mode);
            (md.depth, md.mask)
        }
    };
    Ok(FrameInputs { input_depth, input_validity, sparse_depth: sparse, sparse_validity: sparse_valid })
}

/// A crop window: top-left corner and size, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crop {
    pub left: u32,
    pub top: u32,
    pub width: u32,
    pub height: u32,
}

impl Crop {
    /// The whole `width x height` image.
    pub fn full(width: u32, height: u32) -> Crop {
        Crop { left: 0, top: 0, width, height }
    }
}

/// `[3, H, W]` values in [0, 1] of the crop of an RGB image.
pub fn image_chw(img: &RgbImage, crop: &Crop, out: &mut Vec<f32>) {
    let (w, h) = (crop.width as usize, crop.height as usize);
    let start = out.len();
    out.resize(start + 3 * w * h, 0.0);
    let dst = &mut out[start..];
    for y in 0..h {
        for x in 0..w {
            let p = img.get_pixel(crop.left + x as u32, crop.top + y as u32).0;
            for c in 0..3 {
                dst[c * w * h + y * w + x] = p[c] as f32 / 255.0;
            }
        }
    }
}
/// Appends the crop of a row-major `width`-wide map.
pub fn crop_map<T: Copy>(data: &[T], width: u32, crop: &Crop, mut f: impl FnMut(T) -> f32, out: &mut Vec<f32>) {
    for y in crop.top..crop.top + crop.height {
        let row = y as usize * width as usize;
        out.extend(data[row + crop.left as usize..row + (crop.left + crop.width) as usize].iter().map(|&v| f(v)));
    }
}
/// Row-major 3x3 K.
pub fn k_row_major(k: &Intrinsics) -> [f32; 9] {
    [k.fx as f32, 0.0, k.cx as f32, 0.0, k.fy as f32, k.cy as f32, 0.0, 0.0, 1.0]
}

#[cfg(test)]
mod tests {
    use super::*;
    use structmdc_features::{FeatureBudget, LineFeature, PointFeature};
    use structmdc_raster::FillMode;
    use tch::Device;

    /// A 640x480 frame holding 150 ranked points (25 px apart) and 60 ranked lines, as prepare writes.
    fn ranked_frame() -> FrameFeatures {
        let mut ff = FrameFeatures::new(640, 480, Intrinsics::VOID);
        ff.points = (0..150).map(|i| PointFeature::new(10.0 + (i % 25) as f64 * 25.0, 300.0 + (i / 25) as f64 * 25.0, 2.0)).collect();
        ff.lines = (0..60)
            .map(|i| {
                LineFeature::new(
                    PointFeature::new(10.0, 10.0 + i as f64 * 4.0, 2.0),
                    PointFeature::new(400.0 - i as f64, 10.0 + i as f64 * 4.0, 2.0),
                )
            })
            .collect();
        ff
    }

    #[test]
    fn p_gets_150_points_and_the_line_variants_150_features_in_total() {
        let ff = ranked_frame();
        let p = InputSpec::for_variant(Variant::P).budgeted(&ff);
        assert_eq!((p.points.len(), p.lines.len()), (150, 0), "KBNet with VOID-150's 150 points");
        for v in [Variant::PL, Variant::PLM, Variant::PLMR] {
            let b = InputSpec::for_variant(v).budgeted(&ff);
            assert_eq!(b.points.len() + b.lines.len(), 150, "{v}");
            assert_eq!(b.lines.len(), 60, "{v}: all 60 lines fit in the line share of 75");
            assert_eq!(b.points[..], ff.points[..90], "{v}: the strongest points fill the rest");
        }
        let all = InputSpec { budget: FeatureBudget::unconstrained(), ..InputSpec::for_variant(Variant::PL) }.budgeted(&ff);
        assert_eq!((all.points.len(), all.lines.len()), (150, 60));
    }

    #[test]
    fn the_sparse_target_keeps_the_features_augmentation_removed() {
        let ff = ranked_frame();
        for v in [Variant::P, Variant::PL, Variant::PLMR] {
            let spec = InputSpec::for_variant(v);
            let target = spec.budgeted(&ff);
            // The input loses every other feature, as the training augmentation removes some.
            let mut input = target.clone();
            input.points = target.points.iter().step_by(2).cloned().collect();
            input.lines = target.lines.iter().step_by(2).cloned().collect();
            let with_removal = frame_inputs(&target, &input, &spec).unwrap();
            let without = frame_inputs(&target, &target, &spec).unwrap();
            assert_eq!(with_removal.sparse_depth, without.sparse_depth, "{v}: the loss target changed");
            assert_eq!(with_removal.sparse_validity, without.sparse_validity, "{v}");
            let count = |m: &Mask| m.data.iter().filter(|&&b| b).count();
            assert!(count(&with_removal.input_validity) < count(&without.input_validity), "{v}: the input kept everything");
            if v == Variant::P {
                // KBNet supervises its own input: points only, no line pixels.
                assert_eq!(count(&without.sparse_validity), 150);
            } else {
                assert!(count(&without.sparse_validity) > 150 + 60 * 100);
            }
        }
    }

    #[test]
    fn pool_variants_take_the_outlier_filtered_validity() {
        // A far point (5 m) beside a near one (1 m): KBNet's filter drops the far one from the validity.
        let depth = Tensor::zeros([1, 1, 9, 9], (tch::Kind::Float, Device::Cpu));
        let _ = depth.get(0).get(0).get(4).get(3).fill_(1.0);
        let _ = depth.get(0).get(0).get(4).get(5).fill_(5.0);
        let validity = depth.gt(0.0).to_kind(tch::Kind::Float);
        let p = network_validity(&InputSpec::for_variant(Variant::P), &depth, &validity).unwrap();
        assert_eq!(p.sum(tch::Kind::Float).double_value(&[]), 1.0);
        assert_eq!(p.double_value(&[0, 0, 4, 3]), 1.0);
        let mdr = network_validity(&InputSpec::for_variant(Variant::PLMR), &depth, &validity).unwrap();
        assert_eq!(mdr.sum(tch::Kind::Float).double_value(&[]), 2.0);
        let off = network_validity(&InputSpec { validity_filter: None, ..InputSpec::for_variant(Variant::P) }, &depth, &validity).unwrap();
        assert_eq!(off.sum(tch::Kind::Float).double_value(&[]), 2.0);
    }

    #[test]
    fn inputs_per_variant() {
        let ff = ranked_frame();
        let mk = |variant| InputSpec { fill_mode: FillMode::Plane, ..InputSpec::for_variant(variant) };
        let p = frame_inputs(&ff, &ff, &mk(Variant::P)).unwrap();
        let pl = frame_inputs(&ff, &ff, &mk(Variant::PL)).unwrap();
        let m = frame_inputs(&ff, &ff, &mk(Variant::PLMR)).unwrap();
        let count = |m: &Mask| m.data.iter().filter(|&&b| b).count();
        // Points only: one pixel each (they are 25 px apart).
        assert_eq!(count(&p.input_validity), 150);
        // Lines add their pixels (330 to 390 px long each, 4 px apart, above the points).
        assert!(count(&pl.input_validity) > 150 + 60 * 300);
        // P supervises its own points; the others points and line pixels.
        assert_eq!(p.sparse_validity, p.input_validity);
        assert_eq!(pl.sparse_validity, pl.input_validity);
        assert_eq!(m.sparse_depth, pl.sparse_depth);
        // The mesh covers the hull: many more pixels than the features.
        assert!(count(&m.input_validity) > count(&pl.input_validity));
        for (d, v) in m.input_depth.data.iter().zip(&m.input_validity.data) {
            assert_eq!(*d > 0.0, *v);
        }
    }

    #[test]
    fn image_crop_layout_is_chw() {
        let mut img = RgbImage::new(4, 3);
        img.put_pixel(2, 1, image::Rgb([255, 51, 0]));
        let mut out = Vec::new();
        image_chw(&img, &Crop { left: 1, top: 1, width: 2, height: 2 }, &mut out);
        assert_eq!(out.len(), 12);
        // Pixel (2,1) is crop (1,0): index y*w + x = 1 in each plane.
        assert_eq!(out[1], 1.0);
        assert!((out[4 + 1] - 0.2).abs() < 1e-6);
        assert_eq!(out[8 + 1], 0.0);
        assert_eq!(out.iter().filter(|&&v| v != 0.0).count(), 2);
    }
}
