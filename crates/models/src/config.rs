//! Model configuration: the ablation variant, filter counts, pooling kernels, depth range; device parsing.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use tch::Device;

use crate::error::ModelError;

/// The four ablation variants of the paper's Table IV; each changes one thing.
///
/// | variant | `depth` input | `validity` input | front end |
/// |---|---|---|---|
/// | `P` (KBNet) | sparse depth of point features | validity map | sparse-to-dense pool |
/// | `P+L` | sparse depth of points and line pixels | validity map | sparse-to-dense pool |
/// | `P+L+M` | mesh depth | mesh mask | sparse-to-dense pool |
/// | `P+L+M+R` (Struct-MDC) | mesh depth | ignored (MDR takes `mask = z_m > 0` itself) | MDR (also reads RGB) |
///
/// `P`, `P+L` and `P+L+M` are the same network (identical variables); only their data differ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Variant {
    #[serde(rename = "P")]
    P,
    #[serde(rename = "P+L")]
    PL,
    #[serde(rename = "P+L+M")]
    PLM,
    #[serde(rename = "P+L+M+R")]
    PLMR,
}

impl Variant {
    pub const ALL: [Variant; 4] = [Variant::P, Variant::PL, Variant::PLM, Variant::PLMR];

    /// The paper's name ("P", "P+L", "P+L+M", "P+L+M+R"), as in serde.
    pub fn name(self) -> &'static str {
        match self {
            Variant::P => "P",
            Variant::PL => "P+L",
            Variant::PLM => "P+L+M",
            Variant::PLMR => "P+L+M+R",
        }
    }

    /// Whether the MDR module replaces KBNet's sparse-to-dense pool.
    pub fn uses_mdr(self) -> bool {
        matches!(self, Variant::PLMR)
    }

    /// Whether the `depth` input is mesh depth (else sparse feature depth).
    pub fn uses_mesh_depth(self) -> bool {
        matches!(self, Variant::PLM | Variant::PLMR)
    }

    /// Whether the sparse depth includes line pixels (only meaningful for the sparse variants).
    pub fn uses_lines(self) -> bool {
        !matches!(self, Variant::P)
    }
}

impl fmt::Display for Variant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Variant {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "P" | "p" | "kbnet" | "KBNet" => Ok(Variant::P),
            "P+L" | "p+l" => Ok(Variant::PL),
            "P+L+M" | "p+l+m" => Ok(Variant::PLM),
            "P+L+M+R" | "p+l+m+r" | "struct-mdc" | "Struct-MDC" => Ok(Variant::PLMR),
            other => Err(ModelError::InvalidConfig(format!("unknown variant {other:?}: expected P, P+L, P+L+M or P+L+M+R"))),
        }
    }
}

/// Everything that fixes the depth network's variables and its output range.
///
/// Defaults are the VOID/NYUv2/PLAD values of docs/method.md §4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub variant: Variant,
    /// Min-pool kernel sizes of the sparse-to-dense pool (odd, > 1). VOID: [15, 17].
    pub min_pool_sizes: Vec<i64>,
    /// Max-pool kernel sizes of the sparse-to-dense pool (odd, > 1). VOID: [23, 27, 29].
    pub max_pool_sizes: Vec<i64>,
    /// Number of 1x1 convolutions after the pool pyramid (3).
    pub n_pool_convs: usize,
    /// Channels produced by the front end (sparse-to-dense pool or MDR), n = 8.
    pub front_end_channels: i64,
    /// Image-branch filters per encoder level: [48, 96, 192, 384, 384].
    pub encoder_image_filters: Vec<i64>,
    /// Depth-branch filters per encoder level: [16, 32, 64, 128, 128].
    pub encoder_depth_filters: Vec<i64>,
    /// Decoder block filters from 1/16 to full resolution: [256, 128, 128, 64, 12].
    pub decoder_filters: Vec<i64>,
    /// Output depth range in metres: depth = d_min / (s + d_min / d_max).
    pub d_min: f64,
    pub d_max: f64,
    /// Negative slope of every LeakyReLU (0.2).
    pub leaky_relu_slope: f64,
    /// Which intrinsics the back-projection blocks below half resolution use: each level's own
    /// (the paper, and the default for networks trained here) or the half-resolution level's, as the
    /// authors' released code computes them (what their released weights were trained with; set by
    /// `import`). See [`IntrinsicsScaling`].
    #[serde(default)]
    pub intrinsics_scaling: IntrinsicsScaling,
    /// What the decoder's output becomes: depth everywhere (the paper's head, the default) or,
    /// inside the mesh, a correction of the mesh depth ([`OutputHead::MeshResidual`]; P+L+M and
    /// P+L+M+R only). Left out of `config.json` when the default.
    #[serde(default, skip_serializing_if = "OutputHead::is_paper")]
    pub output_head: OutputHead,
}

/// The depth network's output head.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OutputHead {
    /// `d_min / (sigmoid(x) + d_min / d_max)` at every pixel (KBNet's and the paper's).
    #[default]
    Depth,
    /// `b * 2^tanh(r)`, `b` the input mesh depth filled outward beyond its hull
    /// ([`crate::fill_outward`]: about the nearest mesh depth, as the classical dense row) and `r`
    /// from a second 3x3 output convolution that starts at zero: an untrained network returns that
    /// dense mesh, a trained one moves it by at most a factor of 2. The paper's head only where no
    /// mesh depth reaches (a frame without mesh). Why: at CPU scale the networks lose to the mesh
    /// and its nearest fill both inside the hull and, most, outside it
    /// (docs/results/ablation-synth-small.md). Not in the paper.
    MeshResidual,
}

impl OutputHead {
    pub fn is_paper(&self) -> bool {
        *self == OutputHead::Depth
    }
}

/// How the encoder scales K for the calibrated back-projection blocks at 1/4 and 1/8 resolution.
///
/// KBNet's and Struct-MDC's released encoders compute the scale inside a nested helper from the
/// enclosing function's variables of the 1/2 level instead of from its arguments, so every block
/// after the first back-projects with the 1/2-resolution intrinsics although its pixel grid is
/// smaller. The paper describes per-level scaling. Their released weights were trained with the
/// quirk, so running them faithfully needs it (docs/authors-code.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntrinsicsScaling {
    /// K scaled to each block's own resolution (the paper).
    #[default]
    PerLevel,
    /// Every block from 1/2 resolution on uses the 1/2-resolution K (the authors' code).
    HalfResolution,
}

impl ModelConfig {
    /// The configuration of docs/method.md §4 for one ablation variant.
    pub fn for_variant(variant: Variant) -> Self {
        ModelConfig {
            variant,
            min_pool_sizes: vec![15, 17],
            max_pool_sizes: vec![23, 27, 29],
            n_pool_convs: 3,
            front_end_channels: 8,
            encoder_image_filters: vec![48, 96, 192, 384, 384],
            encoder_depth_filters: vec![16, 32, 64, 128, 128],
            decoder_filters: vec![256, 128, 128, 64, 12],
            d_min: 0.1,
            d_max: 8.0,
            leaky_relu_slope: 0.2,
            intrinsics_scaling: IntrinsicsScaling::PerLevel,
            output_head: OutputHead::Depth,
        }
    }

    /// A small network of the same topology, for tests and quick experiments.
    pub fn tiny(variant: Variant) -> Self {
        ModelConfig {
            min_pool_sizes: vec![3, 5],
            max_pool_sizes: vec![3, 7],
            encoder_image_filters: vec![8, 8, 16, 16, 16],
            encoder_depth_filters: vec![4, 4, 8, 8, 8],
            decoder_filters: vec![16, 16, 8, 8, 4],
            ..Self::for_variant(variant)
        }
    }

    /// The smallest output value the output head can produce (s -> 1): d_min d_max / (d_max + d_min).
    ///
    /// KBNet's head `d_min / (s + d_min / d_max)` with `s` in (0, 1) spans (this, d_max): the lower end is
    /// slightly *below* d_min (0.0988 m for 0.1 / 8.0).
    pub fn output_lower_bound(&self) -> f64 {
        self.d_min / (1.0 + self.d_min / self.d_max)
    }

    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::InvalidConfig(m));
        for (what, k) in self.min_pool_sizes.iter().map(|k| ("min", k)).chain(self.max_pool_sizes.iter().map(|k| ("max", k))) {
            if *k < 3 || k % 2 == 0 {
                return bad(format!("{what}-pool kernel {k} must be odd and at least 3 (same padding)"));
            }
        }
        if self.min_pool_sizes.len() + self.max_pool_sizes.len() == 0 && !self.variant.uses_mdr() {
            return bad("the sparse-to-dense pool needs at least one kernel".into());
        }
        if self.n_pool_convs == 0 {
            return bad("n_pool_convs must be at least 1".into());
        }
        if self.front_end_channels < 1 {
            return bad(format!("front_end_channels {} must be positive", self.front_end_channels));
        }
        for (name, v) in [
            ("encoder_image_filters", &self.encoder_image_filters),
            ("encoder_depth_filters", &self.encoder_depth_filters),
            ("decoder_filters", &self.decoder_filters),
        ] {
            if v.len() != 5 {
                return bad(format!("{name} needs 5 entries (one per level), got {}", v.len()));
            }
            if v.iter().any(|&c| c < 1) {
                return bad(format!("{name} {v:?} must be positive"));
            }
        }
        if self.output_head == OutputHead::MeshResidual && !self.variant.uses_mesh_depth() {
            return bad(format!("output head mesh-residual needs mesh depth (P+L+M or P+L+M+R), not {}", self.variant.name()));
        }
        if !(self.d_min > 0.0 && self.d_max > self.d_min && self.d_max.is_finite()) {
            return bad(format!("need 0 < d_min < d_max, got d_min {} d_max {}", self.d_min, self.d_max));
        }
        if !(self.leaky_relu_slope >= 0.0 && self.leaky_relu_slope < 1.0) {
            return bad(format!("leaky_relu_slope {} must be in [0, 1)", self.leaky_relu_slope));
        }
        Ok(())
    }
}

/// Configuration of the pose network (training only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseNetConfig {
    /// Stem + four ResNet stages: [16, 32, 64, 128, 256].
    pub encoder_filters: Vec<i64>,
    /// Residual blocks per stage: [2, 2, 2, 2] (ResNet-18).
    pub blocks: Vec<usize>,
    /// The decoder's 3x3/2 convolutions: [256, 256].
    pub decoder_filters: Vec<i64>,
    /// Scale of the spatially averaged 6-vector (0.01).
    pub output_scale: f64,
}

impl Default for PoseNetConfig {
    fn default() -> Self {
        PoseNetConfig {
            encoder_filters: vec![16, 32, 64, 128, 256],
            blocks: vec![2, 2, 2, 2],
            decoder_filters: vec![256, 256],
            output_scale: 0.01,
        }
    }
}

impl PoseNetConfig {
    pub fn tiny() -> Self {
        PoseNetConfig {
            encoder_filters: vec![4, 8, 8, 16, 16],
            blocks: vec![1, 1, 1, 1],
            decoder_filters: vec![16, 16],
            output_scale: 0.01,
        }
    }

    pub fn validate(&self) -> Result<(), ModelError> {
        if self.encoder_filters.len() != self.blocks.len() + 1 {
            return Err(ModelError::InvalidConfig(format!(
                "pose net: encoder_filters ({}) must have one more entry than blocks ({})",
                self.encoder_filters.len(),
                self.blocks.len()
            )));
        }
        if self.encoder_filters.iter().chain(&self.decoder_filters).any(|&c| c < 1) || self.blocks.contains(&0) {
            return Err(ModelError::InvalidConfig("pose net: filters and block counts must be positive".into()));
        }
        Ok(())
    }
}

/// Parses "cpu", "cuda" or "cuda:N"; a CUDA device is an error where libtorch has no CUDA.
pub fn parse_device(s: &str) -> Result<Device, ModelError> {
    let t = s.trim().to_ascii_lowercase();
    let device = match t.as_str() {
        "cpu" => return Ok(Device::Cpu),
        "cuda" | "gpu" => Device::Cuda(0),
        _ => match t.strip_prefix("cuda:").map(str::parse::<usize>) {
            Some(Ok(i)) => Device::Cuda(i),
            _ => return Err(ModelError::UnknownDevice(s.to_string())),
        },
    };
    if !tch::Cuda::is_available() {
        return Err(ModelError::CudaUnavailable(s.to_string()));
    }
    if let Device::Cuda(i) = device {
        let n = tch::Cuda::device_count();
        if i as i64 >= n {
            return Err(ModelError::CudaUnavailable(format!("{s} (only {n} CUDA devices)")));
        }
    }
    Ok(device)
}

/// The name `parse_device` accepts for a device.
pub fn device_name(d: Device) -> String {
    match d {
        Device::Cpu => "cpu".into(),
        Device::Cuda(i) => format!("cuda:{i}"),
        other => format!("{other:?}").to_lowercase(),
    }
}
