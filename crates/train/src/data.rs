//! The prepared dataset: training triplets and test frames, per-sample loading, random crops,
//! feature-removal augmentation and the network inputs recomputed from the remaining features.
//!
//! Everything here is plain Rust (`Vec<f32>`), so samples can be built on worker threads; tensors
//! are made on the training thread (see [`crate::loader`]).
//!
//! Why the network input is recomputed instead of read from the prepared PNGs: feature removal
//! must change the input the network sees (sparse depth, or the structural sketch built from the
//! remaining features), not just thin a precomputed mesh. The sketch (CDT + scan conversion) takes
//! a few milliseconds a frame, so it fits in the loader's budget. It is built on the full image
//! and then cropped, as the reference crops its precomputed maps: a crop never cuts triangles.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rand::seq::index::sample as sample_indices;
use rand::Rng;
use structmdc_features::layout::{intrinsics_path, FileKind, PreparedFrame, MANIFEST_FILE, TEST_FRAMES_FILE, TRAIN_TRIPLETS_FILE};
use structmdc_features::{
    read_depth_png, read_features_json, read_intrinsics, read_rgb, DepthMap, FrameFeatures, Intrinsics, Mask, RgbImage,
};
use structmdc_infer::{
    crop_map, frame_inputs, image_chw, inference_input, inference_input_from_maps, k_row_major, Crop, InferenceInput, InputSpec,
    PrecomputedDepth,
};
use structmdc_models::Variant;

use crate::config::{AugmentConfig, CropType, AUTHORS_TRAINING_K_OFFSET_PX};
use crate::error::{Result, TrainError};

/// Reads a `<sequence>/<timestamp>` entry of a frame list.
fn parse_entry(entry: &str, list: &Path, line: usize) -> Result<PreparedFrame> {
    PreparedFrame::parse(entry).ok_or_else(|| TrainError::data(list, format!("line {line}: {entry:?} is not <sequence>/<timestamp>")))
}

/// A training sample: `(t-k, t, t+k)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Triplet {
    pub prev: PreparedFrame,
    pub target: PreparedFrame,
    pub next: PreparedFrame,
}

/// The prepared layout's lists and per-sequence intrinsics.
#[derive(Debug, Clone, Default)]
pub struct PreparedData {
    pub root: PathBuf,
    pub triplets: Vec<Triplet>,
    pub test_frames: Vec<PreparedFrame>,
    intrinsics: HashMap<String, Intrinsics>,
    /// The mesh variants take the prepared `mesh_depth/` (the release's own mesh) instead of a CDT of
    /// the features: the manifest says `"release_mesh": true` (PLAD, whose `mesh_uv` triangles are
    /// the authors'; the authors' processed VOID, whose mesh depth is used as given), or, in a
    /// manifest older than that field, `"dataset": "plad"`.
    pub release_mesh: bool,
    /// Training samples' K gets the authors' further shift of `cx` and `cy`
    /// ([`crate::TrainConfig::authors_training_k_offset`]); validation frames' does not. `false`
    /// from [`PreparedData::open`]; [`crate::TrainConfig::open_data`] sets it from the configuration.
    pub authors_training_k_offset: bool,
}

fn read_lines(path: &Path) -> Result<Vec<(usize, String)>> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
    Ok(text.lines().enumerate().map(|(i, l)| (i + 1, l.trim().to_string())).filter(|(_, l)| !l.is_empty() && !l.starts_with('#')).collect())
}

impl PreparedData {
    /// Reads `train_triplets.txt`, `test_frames.txt` (may be missing: no validation) and the
    /// `K.txt` of every sequence they mention.
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        let list = root.join(TRAIN_TRIPLETS_FILE);
        let mut triplets = Vec::new();
        for (line, text) in read_lines(&list)? {
            let parts: Vec<&str> = text.split_whitespace().collect();
            if parts.len() != 3 {
                return Err(TrainError::data(&list, format!("line {line}: expected three frames, got {}", parts.len())));
            }
            let f = |i: usize| parse_entry(parts[i], &list, line);
            let t = Triplet { prev: f(0)?, target: f(1)?, next: f(2)? };
            if t.prev.sequence != t.target.sequence || t.next.sequence != t.target.sequence {
                return Err(TrainError::data(&list, format!("line {line}: the three frames must be of one sequence")));
            }
            triplets.push(t);
        }
        let test_list = root.join(TEST_FRAMES_FILE);
        let mut test_frames = Vec::new();
        if test_list.exists() {
            for (line, text) in read_lines(&test_list)? {
                test_frames.push(parse_entry(&text, &test_list, line)?);
            }
        }
        let mut intrinsics = HashMap::new();
        for seq in triplets.iter().map(|t| &t.target.sequence).chain(test_frames.iter().map(|f| &f.sequence)) {
            if !intrinsics.contains_key(seq) {
                intrinsics.insert(seq.clone(), read_intrinsics(intrinsics_path(&root, seq))?);
            }
        }
        // The manifest says whether the mesh is the release's; a layout without one is meshed from
        // its features.
        let release_mesh = std::fs::read_to_string(root.join(MANIFEST_FILE))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .is_some_and(|m| m["release_mesh"] == true || m["dataset"] == "plad");
        Ok(PreparedData { root, triplets, test_frames, intrinsics, release_mesh, authors_training_k_offset: false })
    }

    pub fn intrinsics(&self, sequence: &str) -> Option<Intrinsics> {
        self.intrinsics.get(sequence).copied()
    }

    /// Holds `sequences` out of training: their triplets are dropped and their frames (each target
    /// once, in list order) become the frames validation scores. Errors if a sequence has no
    /// triplets (a misspelt name must not silently validate on nothing).
    pub fn hold_out(&mut self, sequences: &[String]) -> Result<()> {
        if sequences.is_empty() {
            return Ok(());
        }
        let list = self.root.join(TRAIN_TRIPLETS_FILE);
        for s in sequences {
            if !self.triplets.iter().any(|t| &t.target.sequence == s) {
                return Err(TrainError::data(&list, format!("validation sequence {s:?} has no training triplets")));
            }
        }
        let (held, kept): (Vec<Triplet>, Vec<Triplet>) = self.triplets.drain(..).partition(|t| sequences.contains(&t.target.sequence));
        self.triplets = kept;
        let mut frames: Vec<PreparedFrame> = Vec::new();
        for t in held {
            if !frames.contains(&t.target) {
                frames.push(t.target);
            }
        }
        self.test_frames = frames;
        Ok(())
    }
}

/// Removes `round(fraction * n)` of the `n` features (points and lines together), chosen
/// uniformly without replacement. Returns how many were removed.
pub fn remove_features(ff: &mut FrameFeatures, fraction: f64, rng: &mut impl Rng) -> usize {
    let n = ff.points.len() + ff.lines.len();
    let k = ((fraction.clamp(0.0, 1.0) * n as f64).round() as usize).min(n);
    if k == 0 {
        return 0;
    }
    let mut drop = vec![false; n];
    for i in sample_indices(rng, n, k).into_iter() {
        drop[i] = true;
    }
    let np = ff.points.len();
    let mut i = 0;
    ff.points.retain(|_| {
        i += 1;
        !drop[i - 1]
    });
    let mut j = np;
    ff.lines.retain(|_| {
        j += 1;
        !drop[j - 1]
    });
    k
}

/// The authors' removal on a fixed mesh (`remove_random_nonzero`): with the augmentation's
/// probability, a fraction (drawn from its range) of the non-zero pixels is set to 0. Used where the
/// mesh is the release's own (PLAD), which cannot be re-built from fewer features.
pub fn remove_mesh_pixels(depth: &mut DepthMap, aug: &AugmentConfig, rng: &mut impl Rng) -> usize {
    let apply = rng.gen::<f64>() < aug.feature_removal_probability;
    let [lo, hi] = aug.feature_removal_fraction;
    let fraction = lo + (hi - lo) * rng.gen::<f64>();
    if !apply {
        return 0;
    }
    let mut removed = 0;
    for z in depth.data.iter_mut().filter(|z| **z > 0.0) {
        if rng.gen::<f64>() < fraction {
            *z = 0.0;
            removed += 1;
        }
    }
    removed
}

/// A prepared mesh depth as the mesh variants' input `(depth, mask = depth > 0)`.
fn release_mesh_input(data: &PreparedData, f: &PreparedFrame, w: u32, h: u32) -> Result<DepthMap> {
    Ok(structmdc_features::read_depth_png_sized(f.path(&data.root, FileKind::MeshDepth), w, h)?)
}

fn mask_of(depth: &DepthMap) -> Mask {
    Mask { width: depth.width, height: depth.height, data: depth.data.iter().map(|&z| z > 0.0).collect() }
}

/// The feature-removal augmentation for one sample: with `probability`, removes a fraction drawn
/// uniformly from `fraction`. Returns the number removed.
pub fn augment_features(ff: &mut FrameFeatures, aug: &AugmentConfig, rng: &mut impl Rng) -> usize {
    // Both draws always happen, so the random stream does not depend on the outcome.
    let apply = rng.gen::<f64>() < aug.feature_removal_probability;
    let [lo, hi] = aug.feature_removal_fraction;
    let fraction = lo + (hi - lo) * rng.gen::<f64>();
    if apply {
        remove_features(ff, fraction, rng)
    } else {
        0
    }
}

/// A random (or centred) `height x width` window of a `img_w x img_h` image.
pub fn random_crop(img_w: u32, img_h: u32, height: u32, width: u32, random: bool, rng: &mut impl Rng) -> Option<Crop> {
    if width > img_w || height > img_h {
        return None;
    }
    let (left, top) = if random {
        (rng.gen_range(0..=img_w - width), rng.gen_range(0..=img_h - height))
    } else {
        ((img_w - width) / 2, (img_h - height) / 2)
    };
    Some(Crop { left, top, width, height })
}

/// The authors' random crop (`datasets.random_crop`): centred by default; with `horizontal`, a
/// random column (with `anchored`: left, centre or right); with `vertical`, on 30% of the
/// samples a random row (with `anchored`: centre or bottom); `bottom` always takes the bottom
/// rows. `aug.random_crop` off: the centre crop.
pub fn authors_crop(img_w: u32, img_h: u32, height: u32, width: u32, aug: &AugmentConfig, rng: &mut impl Rng) -> Option<Crop> {
    if width > img_w || height > img_h {
        return None;
    }
    let (dw, dh) = (img_w - width, img_h - height);
    let (mut left, mut top) = (dw / 2, dh / 2);
    if !aug.random_crop {
        return Some(Crop { left, top, width, height });
    }
    let has = |t: CropType| aug.crop_types.contains(&t);
    let anchored = has(CropType::Anchored);
    // Every draw happens whatever the outcome, so the random stream does not depend on it.
    let (u_x, u_y, p_vertical) = (rng.gen::<f64>(), rng.gen::<f64>(), rng.gen::<f64>());
    let pick = |anchors: &[f64], u: f64, d: u32| -> u32 {
        if anchored {
            (anchors[((u * anchors.len() as f64) as usize).min(anchors.len() - 1)] * d as f64) as u32
        } else {
            ((u * d as f64) as u32).min(d.saturating_sub(1))
        }
    };
    if has(CropType::Horizontal) {
        left = pick(&[0.0, 0.5, 1.0], u_x, dw);
    }
    if has(CropType::Bottom) {
        top = dh;
    } else if has(CropType::Vertical) && p_vertical <= 0.3 {
        top = pick(&[0.5, 1.0], u_y, dh);
    }
    Some(Crop { left, top, width, height })
}

/// One training sample as plain arrays (crop size `h x w`).
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// `[3, h, w]` each: I_t, I_{t-k}, I_{t+k}.
    pub image: Vec<f32>,
    pub image_prev: Vec<f32>,
    pub image_next: Vec<f32>,
    /// `[1, h, w]` each.
    pub input_depth: Vec<f32>,
    pub input_validity: Vec<f32>,
    pub sparse_depth: Vec<f32>,
    pub sparse_validity: Vec<f32>,
    /// Row-major 3x3 K of the crop.
    pub k: [f32; 9],
    pub crop: Crop,
    /// The whole frames I_t, I_{t-k}, I_{t+k} for the pose network, when asked for: their `[height,
    /// width]` and `[3, 3, height, width]` values (frame, channel, row, column).
    pub whole_frames: Option<([u32; 2], Vec<f32>)>,
    pub features_kept: usize,
    pub features_removed: usize,
}

fn check_size(path: &Path, img: &RgbImage, w: u32, h: u32) -> Result<()> {
    if img.dimensions() != (w, h) {
        return Err(TrainError::data(path, format!("image is {:?}, the target frame is {w}x{h}", img.dimensions())));
    }
    Ok(())
}

/// The K of a training sample cropped at `crop`: the principal point shifted by the crop, and with
/// `authors_offset` by [`AUTHORS_TRAINING_K_OFFSET_PX`] more, as the authors' `random_crop` does.
pub fn training_k(k: &Intrinsics, crop: &Crop, authors_offset: bool) -> Intrinsics {
    let k = k.cropped(crop.left as f64, crop.top as f64);
    if authors_offset {
        k.cropped(AUTHORS_TRAINING_K_OFFSET_PX, AUTHORS_TRAINING_K_OFFSET_PX)
    } else {
        k
    }
}

/// Loads and augments one training triplet. All randomness comes from `rng`.
pub fn load_sample(
    data: &PreparedData,
    t: &Triplet,
    crop_hw: [u32; 2],
    spec: &InputSpec,
    aug: &AugmentConfig,
    whole_frames: bool,
    rng: &mut impl Rng,
) -> Result<Sample> {
    let root = &data.root;
    let target_path = t.target.path(root, FileKind::Image);
    let img = read_rgb(&target_path)?;
    let (w, h) = img.dimensions();
    let prev = read_rgb(t.prev.path(root, FileKind::Image))?;
    check_size(&t.prev.path(root, FileKind::Image), &prev, w, h)?;
    let next = read_rgb(t.next.path(root, FileKind::Image))?;
    check_size(&t.next.path(root, FileKind::Image), &next, w, h)?;
    let k = data
        .intrinsics(&t.target.sequence)
        .ok_or_else(|| TrainError::data(root, format!("no K.txt for sequence {}", t.target.sequence)))?;
    let features_path = t.target.path(root, FileKind::Features);
    let all = read_features_json(&features_path)?;
    if (all.width, all.height) != (w, h) {
        return Err(TrainError::data(&features_path, format!("features are for {}x{}, the image is {w}x{h}", all.width, all.height)));
    }
    let crop = authors_crop(w, h, crop_hw[0], crop_hw[1], aug, rng).ok_or_else(|| {
        TrainError::data(&target_path, format!("crop {}x{} (h x w) does not fit the {w}x{h} image", crop_hw[0], crop_hw[1]))
    })?;
    let target = spec.budgeted(&all);
    let mut input = target.clone();
    let (inputs, features_removed, features_kept) = if data.release_mesh && spec.variant.uses_mesh_depth() {
        // The release's mesh: pixels removed from it, as the authors do; the target as always.
        let mut mesh = release_mesh_input(data, &t.target, w, h)?;
        let removed = remove_mesh_pixels(&mut mesh, aug, rng);
        let mut inputs = frame_inputs(&target, &target, &InputSpec { variant: Variant::PL, ..*spec })?;
        inputs.input_validity = mask_of(&mesh);
        inputs.input_depth = mesh;
        (inputs, removed, target.len())
    } else {
        let removed = augment_features(&mut input, aug, rng);
        (frame_inputs(&target, &input, spec)?, removed, input.len())
    };
    let mut s = Sample {
        image: Vec::new(),
        image_prev: Vec::new(),
        image_next: Vec::new(),
        input_depth: Vec::new(),
        input_validity: Vec::new(),
        sparse_depth: Vec::new(),
        sparse_validity: Vec::new(),
        k: k_row_major(&training_k(&k, &crop, data.authors_training_k_offset)),
        crop,
        whole_frames: None,
        features_kept,
        features_removed,
    };
    image_chw(&img, &crop, &mut s.image);
    image_chw(&prev, &crop, &mut s.image_prev);
    image_chw(&next, &crop, &mut s.image_next);
    if whole_frames {
        // The images already decoded, uncropped (a pose is the same for any crop of a frame).
        let full = Crop::full(w, h);
        let mut values = Vec::with_capacity(9 * w as usize * h as usize);
        for frame in [&img, &prev, &next] {
            image_chw(frame, &full, &mut values);
        }
        s.whole_frames = Some(([h, w], values));
    }
    crop_map(&inputs.input_depth.data, w, &crop, |v| v, &mut s.input_depth);
    crop_map(&inputs.input_validity.data, w, &crop, |v| v as u8 as f32, &mut s.input_validity);
    crop_map(&inputs.sparse_depth.data, w, &crop, |v| v, &mut s.sparse_depth);
    crop_map(&inputs.sparse_validity.data, w, &crop, |v| v as u8 as f32, &mut s.sparse_validity);
    Ok(s)
}

/// The ground-truth depth of `frame` (`ground_truth/<ts>.png`, metres, 0 = none) inside `crop`,
/// `[1, h, w]` row-major; the map must be `width x height` (the image's size).
pub fn load_ground_truth_crop(data: &PreparedData, frame: &PreparedFrame, crop: &Crop, width: u32, height: u32) -> Result<Vec<f32>> {
    let path = frame.path(&data.root, FileKind::GroundTruth);
    let gt = read_depth_png(&path)?;
    if (gt.width, gt.height) != (width, height) {
        return Err(TrainError::data(&path, format!("ground truth is {}x{}, the image {width}x{height}", gt.width, gt.height)));
    }
    let mut out = Vec::with_capacity(crop.width as usize * crop.height as usize);
    crop_map(&gt.data, width, crop, |v| v, &mut out);
    Ok(out)
}

/// A test frame at full size: image `[3, H, W]`, network input, K, ground truth.
#[derive(Debug, Clone)]
pub struct ValFrame {
    pub input: InferenceInput,
    pub ground_truth: DepthMap,
}

/// Loads a test frame without augmentation or crop.
pub fn load_val_frame(data: &PreparedData, f: &PreparedFrame, spec: &InputSpec) -> Result<ValFrame> {
    let root = &data.root;
    let img = read_rgb(f.path(root, FileKind::Image))?;
    let (w, h) = img.dimensions();
    let gt_path = f.path(root, FileKind::GroundTruth);
    let ground_truth = read_depth_png(&gt_path)?;
    if (ground_truth.width, ground_truth.height) != (w, h) {
        return Err(TrainError::data(
            &gt_path,
            format!("ground truth is {}x{}, the image {w}x{h}", ground_truth.width, ground_truth.height),
        ));
    }
    let features_path = f.path(root, FileKind::Features);
    let ff = read_features_json(&features_path)?;
    if (ff.width, ff.height) != (w, h) {
        return Err(TrainError::data(&features_path, format!("features are for {}x{}, the image is {w}x{h}", ff.width, ff.height)));
    }
    let k = data.intrinsics(&f.sequence).ok_or_else(|| TrainError::data(root, format!("no K.txt for sequence {}", f.sequence)))?;
    if data.release_mesh && spec.variant.uses_mesh_depth() {
        let mesh = release_mesh_input(data, f, w, h)?;
        let validity = mask_of(&mesh);
        let input = inference_input_from_maps(&img, PrecomputedDepth::Mesh { depth: &mesh, validity: Some(&validity) }, &k, spec.variant)?;
        return Ok(ValFrame { input: InferenceInput { validity_filter: spec.validity_filter, ..input }, ground_truth });
    }
    Ok(ValFrame { input: inference_input(&img, &ff, &k, spec)?, ground_truth })
}

#[cfg(test)]
mod tests {
    use super::*;
    use structmdc_features::{LineFeature, PointFeature};
    use structmdc_support::rng_for;

    fn frame(n_points: usize, n_lines: usize) -> FrameFeatures {
        let mut ff = FrameFeatures::new(64, 48, Intrinsics { fx: 50.0, fy: 50.0, cx: 32.0, cy: 24.0 });
        for i in 0..n_points {
            ff.points.push(PointFeature::new(1.0 + i as f64, 2.0, 1.0 + i as f64 * 0.01));
        }
        for i in 0..n_lines {
            let y = 5.0 + i as f64;
            ff.lines.push(LineFeature::new(PointFeature::new(3.0, y, 2.0), PointFeature::new(40.0, y, 2.5)));
        }
        ff
    }

    /// A prepared layout of one sequence of three 64x48 frames and one triplet; returns its K.
    fn tiny_layout(dir: &Path) -> Intrinsics {
        let k = Intrinsics { fx: 50.0, fy: 51.0, cx: 32.0, cy: 24.0 };
        std::fs::create_dir_all(dir.join("s")).unwrap();
        structmdc_features::write_intrinsics(intrinsics_path(dir, "s"), &k).unwrap();
        for ts in ["0", "1", "2"] {
            let f = PreparedFrame::new("s", ts);
            let img = RgbImage::from_fn(64, 48, |x, y| image::Rgb([x as u8 * 3, y as u8 * 5, 7]));
            structmdc_features::write_rgb(f.path(dir, FileKind::Image), &img).unwrap();
            structmdc_features::write_depth_png(f.path(dir, FileKind::GroundTruth), &DepthMap::zeros(64, 48)).unwrap();
            let ff = FrameFeatures { intrinsics: k, ..frame(6, 1) };
            structmdc_features::write_features_json(f.path(dir, FileKind::Features), &ff).unwrap();
        }
        std::fs::write(dir.join(TRAIN_TRIPLETS_FILE), "s/0 s/1 s/2\n").unwrap();
        std::fs::write(dir.join(TEST_FRAMES_FILE), "s/1\n").unwrap();
        k
    }

    #[test]
    fn the_authors_training_k_offset_moves_the_principal_point_of_training_samples_only() {
        let dir = tempfile::tempdir().unwrap();
        let k = tiny_layout(dir.path());
        let cfg: crate::TrainConfig = serde_json::from_value(serde_json::json!({
            "data": dir.path(), "variant": "P", "model_size": "tiny", "steps": 1, "batch_size": 1, "crop": [32, 48],
            "lr_schedule": [[0, 1e-4]], "checkpoint_every": 0, "validate_every": 0, "seed": 0
        }))
        .unwrap();
        assert!(!cfg.authors_training_k_offset, "off by default");
        assert!(serde_json::to_value(&cfg).unwrap().get("authors_training_k_offset").is_none(), "not written when off");
        let plain_data = cfg.open_data().unwrap();
        let theirs_cfg = crate::TrainConfig { authors_training_k_offset: true, ..cfg.clone() };
        assert_eq!(serde_json::to_value(&theirs_cfg).unwrap()["authors_training_k_offset"], true);
        let theirs_data = theirs_cfg.open_data().unwrap();
        assert!(!plain_data.authors_training_k_offset && theirs_data.authors_training_k_offset);
        // It shapes training: a resume under the other setting is refused.
        let check = crate::check_resume(&cfg, &theirs_cfg, 1, 1);
        assert_eq!(crate::resume::describe(&check.refused), "authors_training_k_offset false -> true");

        let spec = InputSpec::for_variant(Variant::P);
        let aug = AugmentConfig { random_crop: false, feature_removal_probability: 0.0, ..AugmentConfig::default() };
        let t = plain_data.triplets[0].clone();
        let load = |d: &PreparedData| load_sample(d, &t, cfg.crop, &spec, &aug, false, &mut rng_for(&[3])).unwrap();
        let (plain, theirs) = (load(&plain_data), load(&theirs_data));
        // The centre 48x32 of 64x48 starts at (8, 8): the crop's shift alone, then 32 px more.
        assert_eq!(plain.crop, Crop { left: 8, top: 8, width: 48, height: 32 });
        assert_eq!(plain.k, [50.0, 0.0, 24.0, 0.0, 51.0, 16.0, 0.0, 0.0, 1.0]);
        assert_eq!(theirs.k, [50.0, 0.0, 24.0 - 32.0, 0.0, 51.0, 16.0 - 32.0, 0.0, 0.0, 1.0]);
        assert_eq!(Sample { k: plain.k, ..theirs.clone() }, plain, "only K differs");
        assert_eq!(training_k(&k, &plain.crop, true), Intrinsics { cx: -8.0, cy: -16.0, ..k });
        // Validation and inference keep the K of the frame.
        for d in [&plain_data, &theirs_data] {
            let v = load_val_frame(d, &d.test_frames[0], &spec).unwrap();
            assert_eq!(v.input.k, k_row_major(&k));
        }
    }

    #[test]
    fn a_manifest_marked_release_mesh_gives_the_mesh_variants_the_prepared_mesh() {
        let dir = tempfile::tempdir().unwrap();
        tiny_layout(dir.path());
        assert!(!PreparedData::open(dir.path()).unwrap().release_mesh, "no manifest: meshed from the features");
        for (manifest, release) in [
            (serde_json::json!({"dataset": "void"}), false),
            (serde_json::json!({"dataset": "void-authors", "release_mesh": true}), true),
            (serde_json::json!({"dataset": "plad"}), true),
            (serde_json::json!({"dataset": "void", "release_mesh": false}), false),
        ] {
            std::fs::write(dir.path().join(MANIFEST_FILE), manifest.to_string()).unwrap();
            assert_eq!(PreparedData::open(dir.path()).unwrap().release_mesh, release, "{manifest}");
        }
    }

    #[test]
    fn crops_fall_where_the_authors_crops_fall() {
        let aug = AugmentConfig::default();
        let (mut lefts, mut tops) = (std::collections::BTreeSet::new(), std::collections::BTreeMap::new());
        let mut rng = rng_for(&[4, 5, 6]);
        for _ in 0..2000 {
            let c = authors_crop(640, 480, 448, 608, &aug, &mut rng).unwrap();
            lefts.insert(c.left);
            *tops.entry(c.top).or_insert(0usize) += 1;
        }
        // Horizontal, anchored: left, centre or right; vertical: 30% of the samples at the centre or bottom anchor.
        assert_eq!(lefts.into_iter().collect::<Vec<_>>(), vec![0, 16, 32]);
        assert_eq!(tops.keys().copied().collect::<Vec<_>>(), vec![16, 32]);
        let bottom = tops[&32] as f64 / 2000.0;
        assert!((bottom - 0.15).abs() < 0.04, "bottom anchor on {bottom} of the samples, expected 0.3 / 2");
        // Without anchors: any column; off: the centre.
        let free = AugmentConfig { crop_types: vec![CropType::Horizontal], ..AugmentConfig::default() };
        let xs: std::collections::BTreeSet<u32> =
            (0..500).map(|_| authors_crop(640, 480, 448, 608, &free, &mut rng).unwrap().left).collect();
        assert!(xs.len() > 20 && xs.iter().all(|&x| x < 32));
        let off = AugmentConfig { random_crop: false, ..AugmentConfig::default() };
        assert_eq!(authors_crop(640, 480, 448, 608, &off, &mut rng).unwrap(), Crop { left: 16, top: 16, width: 608, height: 448 });
    }

    #[test]
    fn removal_removes_the_requested_share() {
        let mut rng = rng_for(&[1, 2, 3]);
        for (np, nl, frac, expect) in [(10, 10, 0.3, 6), (10, 0, 0.6, 6), (0, 0, 0.5, 0), (3, 1, 1.0, 4), (7, 3, 0.0, 0)] {
            let mut ff = frame(np, nl);
            let removed = remove_features(&mut ff, frac, &mut rng);
            assert_eq!(removed, expect);
            assert_eq!(ff.len(), np + nl - expect);
        }
        // The kept features are a subset, in their original order.
        let mut ff = frame(20, 5);
        let orig = ff.clone();
        remove_features(&mut ff, 0.5, &mut rng);
        let mut it = orig.points.iter();
        for p in &ff.points {
            assert!(it.any(|q| q == p));
        }
    }

    #[test]
    fn augmentation_applies_to_about_half_and_within_range() {
        let aug = AugmentConfig::default();
        let mut rng = rng_for(&[9, 0, 0]);
        let mut applied = 0;
        for _ in 0..400 {
            let mut ff = frame(50, 50);
            let r = augment_features(&mut ff, &aug, &mut rng);
            if r > 0 {
                applied += 1;
                assert!((30..=60).contains(&r), "removed {r} of 100");
            }
        }
        assert!((160..=240).contains(&applied), "applied to {applied} of 400");
    }

    #[test]
    fn crop_fits_and_centre_is_centred() {
        let mut rng = rng_for(&[0, 0, 0]);
        for _ in 0..100 {
            let c = random_crop(104, 80, 64, 96, true, &mut rng).unwrap();
            assert!(c.left + c.width <= 104 && c.top + c.height <= 80);
        }
        assert_eq!(random_crop(104, 80, 64, 96, false, &mut rng).unwrap(), Crop { left: 4, top: 8, width: 96, height: 64 });
        assert!(random_crop(104, 80, 81, 96, true, &mut rng).is_none());
        assert_eq!(random_crop(10, 10, 10, 10, true, &mut rng).unwrap().left, 0);
    }
}
