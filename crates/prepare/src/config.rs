//! The three preparation configurations. Each derives serde, so the lead's CLI can take it from
//! flags or a JSON file, and the manifest records it verbatim.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use structmdc_detect::DetectConfig;
use structmdc_features::{Distortion, FeatureBudget};
use structmdc_mesh::MeshConfig;

pub use structmdc_raster::FillMode;

/// Where a VOID frame's point features come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PointSource {
    /// Shi-Tomasi corners detected in the image, depth sampled from ground truth (docs/method.md §3).
    #[default]
    Detect,
    /// VOID's own VIO points (its `sparse_depth` PNG at valid `validity_map` pixels, depth as
    /// given), all of them, in farthest-point order (so any prefix a budget takes is spread over
    /// the image); detected lines are added, pooled by the feature budget.
    Void,
}

/// The two feature budgets a preparation can serve (`--budget paper|unconstrained`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BudgetPreset {
    /// [`FeatureBudget::paper`]: the paper's VOID / NYUv2 budget of 150 features a frame.
    #[default]
    Paper,
    /// [`FeatureBudget::unconstrained`]: every detected feature (the paper's PLAD runs).
    Unconstrained,
}

impl BudgetPreset {
    pub fn budget(self) -> FeatureBudget {
        match self {
            BudgetPreset::Paper => FeatureBudget::paper(),
            BudgetPreset::Unconstrained => FeatureBudget::unconstrained(),
        }
    }
}

/// Options every preparation shares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RunOptions {
    /// Worker threads (`None`: all cores, rayon's default).
    pub threads: Option<usize>,
    /// Only the first N frames of each split (train, then test), for tests and quick looks.
    pub limit: Option<usize>,
    /// Draw an indicatif progress bar and print a summary on stderr (hidden anyway when stderr
    /// is not a terminal).
    pub progress: bool,
    /// Hard-link image, ground truth, pose and K into the output when the file system allows it
    /// (falls back to a copy); `false` always copies.
    pub hard_link: bool,
    /// Re-prepare every frame even if it is stamped done with this configuration.
    pub force: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self { threads: None, limit: None, progress: true, hard_link: true, force: false }
    }
}

/// The paper's undistortion of VOID's frames before line extraction (sec. IV-A;
/// docs/undistortion.md): each frame is remapped from the lens's distorted image into the pinhole
/// image of the same `K`, then `crop_margin` pixels come off every side (640x480 -> 608x448) and
/// `K`'s `cx`, `cy` shift by it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Undistort {
    /// The camera's plumb-bob coefficients. VOID's are not given by its release or anywhere this
    /// project can read, so there is no default: the caller gives them.
    pub distortion: Distortion,
    /// Pixels cropped from each side after undistortion ([`AUTHORS_CROPPED_MARGIN`], 16: the
    /// paper's 608x448 of 640x480).
    #[serde(default = "default_crop_margin")]
    pub crop_margin: u32,
}

fn default_crop_margin() -> u32 {
    AUTHORS_CROPPED_MARGIN
}

impl Undistort {
    /// `distortion` with the paper's 16 px crop.
    pub fn new(distortion: Distortion) -> Self {
        Self { distortion, crop_margin: AUTHORS_CROPPED_MARGIN }
    }
}

/// `cargo xtask prepare-void --root VOID_RELEASE_DIR --density 150 --out DIR [--points detect|void] [--offset 5]
/// [--budget paper|unconstrained]`.
///
/// The feature budget is `detect.budget` ([`FeatureBudget::paper`] by default): the features JSON
/// holds the ranked pool every variant's budget is applied to at load time (the first 150 points
/// for P, up to 150 lines, and the 150 points and lines together P+L gets); the sparse depth,
/// validity and mesh PNGs hold the P+L+M input (`apply_budget(pool, budget, with_lines = true)`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PrepareVoidConfig {
    /// The VOID release folder: the one holding `void_150/` (real VOID or `structmdc-synth` output).
    pub root: PathBuf,
    /// 150, 500 or 1500 (the `void_<density>` folder).
    pub density: u32,
    /// The prepared layout's folder (`docs/prepared-layout.md`).
    pub out: PathBuf,
    pub points: PointSource,
    /// `k` of the training triplets `(t-k, t, t+k)`, in frames of one sequence (5, the authors'
    /// `offset_idx`).
    pub offset: usize,
    /// Every frame must be this `[width, height]`; `None`: the size of the first listed image.
    pub image_size: Option<[u32; 2]>,
    pub detect: DetectConfig,
    pub mesh: MeshConfig,
    /// Mesh depth fill: `plane` (perspective-correct, default) or `image-linear` (the authors' code).
    pub mode: FillMode,
    /// Undistort and crop every frame before feature extraction (`None`, the default: frames as
    /// given; docs/undistortion.md says why).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub undistort: Option<Undistort>,
    #[serde(flatten)]
    pub run: RunOptions,
}

impl Default for PrepareVoidConfig {
    fn default() -> Self {
        Self {
            root: PathBuf::new(),
            density: 150,
            out: PathBuf::new(),
            points: PointSource::Detect,
            offset: 5,
            image_size: None,
            detect: DetectConfig::default(),
            mesh: MeshConfig::default(),
            mode: FillMode::default(),
            undistort: None,
            run: RunOptions::default(),
        }
    }
}

/// The folder of the authors' processed VOID release inside `--root` (their `dataset_name`).
pub const AUTHORS_VOID_DIR: &str = "void_parsed_line";

/// The margin, in pixels on each side, by which the authors cropped their processed VOID frames
/// (608x448 of the 640x480 undistorted frames, whose `K.txt` they keep): their VOID scripts pass
/// `--cropped_margin 16`, and their loaders subtract it from `cx` and `cy`.
pub const AUTHORS_CROPPED_MARGIN: u32 = 16;

/// `cargo xtask prepare-void --layout authors --root DIR --out DIR [--cropped-margin 16] [--offset 5]
/// [--budget unconstrained|paper]`: the authors' processed VOID release
/// (`ROOT/void_parsed_line/data/<seq>/{image,mesh_depth,validity_map,ground_truth}/<ts>.png`,
/// `ROOT/void_parsed_line/data/<seq>/K.txt` and the `{train,test}_{image,mesh_depth,validity_map,
/// ground_truth,intrinsics}.txt` lists, entries relative to `ROOT`).
///
/// Images, mesh depth and validity maps are used as given; `K` is shifted by `cropped_margin`; the
/// features JSON is recovered from their validity pixels with the mesh depth there
/// (`crate::recover`); triplets are those of their `setup_dataset_void.py`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PrepareVoidAuthorsConfig {
    /// The folder holding `void_parsed_line/`.
    pub root: PathBuf,
    /// The prepared layout's folder (`docs/prepared-layout.md`).
    pub out: PathBuf,
    /// Pixels cropped from each side of the frames `K.txt` describes: `cx` and `cy` of the
    /// prepared `K.txt` are `K.txt`'s minus this ([`AUTHORS_CROPPED_MARGIN`], their scripts' value).
    pub cropped_margin: u32,
    /// Their setup's `offset_idx` and `start_idx`: training triplets `(t-k, t, t+k)` for `t` in
    /// `k .. n-2k` of a training sequence's `n` frames (5).
    pub offset: usize,
    /// The budget the features JSON serves: [`FeatureBudget::unconstrained`] by default (every
    /// feature their sketch was made from, as their sparse-depth loss sees them).
    pub budget: FeatureBudget,
    /// Every frame must be this `[width, height]`; `None`: the size of the first listed image.
    pub image_size: Option<[u32; 2]>,
    #[serde(flatten)]
    pub run: RunOptions,
}

impl Default for PrepareVoidAuthorsConfig {
    fn default() -> Self {
        Self {
            root: PathBuf::new(),
            out: PathBuf::new(),
            cropped_margin: AUTHORS_CROPPED_MARGIN,
            offset: 5,
            budget: FeatureBudget::unconstrained(),
            image_size: None,
            run: RunOptions::default(),
        }
    }
}

/// `cargo xtask prepare-nyu --root DIR --out DIR [--offset 5] [--budget paper|unconstrained]`: the
/// sparse-to-dense HDF5 release of NYUv2 (`ROOT/{train,val}/<scene>/<n>.h5`, or
/// `ROOT/nyudepthv2/{train,val}/...`). The budget is `detect.budget`, as for VOID.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PrepareNyuConfig {
    pub root: PathBuf,
    pub out: PathBuf,
    /// `k` of the training triplets, in consecutive files of one scene (5, the authors'
    /// `offset_idx`).
    pub offset: usize,
    pub detect: DetectConfig,
    pub mesh: MeshConfig,
    pub mode: FillMode,
    #[serde(flatten)]
    pub run: RunOptions,
}

impl Default for PrepareNyuConfig {
    fn default() -> Self {
        Self {
            root: PathBuf::new(),
            out: PathBuf::new(),
            offset: 5,
            detect: DetectConfig::default(),
            mesh: MeshConfig::default(),
            mode: FillMode::default(),
            run: RunOptions::default(),
        }
    }
}

/// The four PLAD sequences the paper tests on; every other sequence is training data.
pub const PLAD_TEST_SEQUENCES: [&str; 4] = ["corridor_3", "building_wall_3", "room_5_2", "rest_4_1"];

/// `cargo xtask prepare-plad --root DIR --out DIR [--offset 5] [--budget unconstrained|paper]`: the
/// authors' PLAD release (`ROOT/<seq>/{image,ground_truth,sparse_depth,validity_map,mesh_uv}/`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PreparePladConfig {
    pub root: PathBuf,
    pub out: PathBuf,
    /// `k` of the training triplets, in file-name order within a sequence (5, the authors'
    /// `offset_idx`).
    pub offset: usize,
    /// The budget the features JSON serves: [`FeatureBudget::unconstrained`] by default (the paper
    /// uses every SLAM feature on PLAD). A finite budget keeps that many SLAM points, spread over
    /// the image (farthest-point order: PLAD's points carry no response to rank them by); the mesh
    /// is the release's `mesh_uv` either way.
    pub budget: FeatureBudget,
    /// Sequences of the test split (default: [`PLAD_TEST_SEQUENCES`]).
    pub test_sequences: Vec<String>,
    /// Every frame must be this size (PLAD: 1280x720); `None`: the first listed image's size.
    pub image_size: Option<[u32; 2]>,
    pub mode: FillMode,
    #[serde(flatten)]
    pub run: RunOptions,
}

impl Default for PreparePladConfig {
    fn default() -> Self {
        Self {
            root: PathBuf::new(),
            out: PathBuf::new(),
            offset: 5,
            budget: FeatureBudget::unconstrained(),
            test_sequences: PLAD_TEST_SEQUENCES.iter().map(|s| s.to_string()).collect(),
            image_size: None,
            mode: FillMode::default(),
            run: RunOptions::default(),
        }
    }
}
