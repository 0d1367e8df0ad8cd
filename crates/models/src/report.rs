//! Parameter counts per module and a forward-latency benchmark.

use std::time::Instant;

use serde::{Deserialize, Serialize};
use structmdc_features::median;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::config::{device_name, ModelConfig, PoseNetConfig, Variant};
use crate::error::ModelError;
use crate::layers::ForwardPath;
use crate::model::{DepthCompletionModel, DECODER_PREFIX, ENCODER_PREFIX, MDR_PREFIX, POOL_PREFIX};
use crate::pose::PoseNet;

/// Trainable parameter counts of one variant (batch-norm running statistics are not parameters).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ParameterReport {
    pub variant: Variant,
    /// "sparse-to-dense pool" or "MDR".
    pub front_end_kind: String,
    pub front_end: usize,
    pub encoder: usize,
    pub decoder: usize,
    /// front end + encoder + decoder (the depth network used at inference).
    pub depth_network: usize,
    /// The pose network (training only; the same for every variant).
    pub pose_net: usize,
    /// The depth network as the authors' code builds it: ours plus the weights their forward never
    /// reads (KBNet's level-3 image convolution). KBNet 6,957,764; Struct-MDC 7,136,628.
    pub depth_network_authors: usize,
    /// The pose network as the authors build it (a projection in every residual block): 4,063,104.
    pub pose_net_authors: usize,
}

fn count_prefix(vs: &VarStore, prefix: &str) -> usize {
    // Trainable variables require grad; batch-norm running statistics do not.
    let dotted = format!("{prefix}.");
    vs.variables().iter().filter(|(name, t)| name.starts_with(&dotted) && t.requires_grad()).map(|(_, t)| t.numel()).sum()
}

/// Trainable parameters of the pose network for `cfg`.
pub fn pose_net_parameters(cfg: &PoseNetConfig) -> usize {
    let vs = VarStore::new(Device::Cpu);
    let _net = PoseNet::new(&(vs.root() / "pose"), cfg);
    count_prefix(&vs, "pose")
}

/// Parameter counts per module for one configuration.
pub fn parameter_counts(cfg: &ModelConfig, pose: &PoseNetConfig) -> Result<ParameterReport, ModelError> {
    cfg.validate()?;
    pose.validate()?;
    let vs = VarStore::new(Device::Cpu);
    let _model = DepthCompletionModel::new(&vs.root(), cfg);
    let (kind, prefix) = if cfg.variant.uses_mdr() { ("MDR", MDR_PREFIX) } else { ("sparse-to-dense pool", POOL_PREFIX) };
    let front_end = count_prefix(&vs, prefix);
    let encoder = count_prefix(&vs, ENCODER_PREFIX);
    let decoder = count_prefix(&vs, DECODER_PREFIX);
    let pose_net = pose_net_parameters(pose);
    let ours = (front_end + encoder + decoder) as i64;
    Ok(ParameterReport {
        depth_network_authors: crate::import::authors_parameter_count(cfg, ours) as usize,
        pose_net_authors: crate::import::authors_pose_parameter_count(pose, pose_net as i64) as usize,
        variant: cfg.variant,
        front_end_kind: kind.to_string(),
        front_end,
        encoder,
        decoder,
        depth_network: front_end + encoder + decoder,
        pose_net,
    })
}

/// Parameter counts of all four variants with the spec's configuration.
pub fn parameter_table() -> Result<Vec<ParameterReport>, ModelError> {
    Variant::ALL.iter().map(|&v| parameter_counts(&ModelConfig::for_variant(v), &PoseNetConfig::default())).collect()
}

/// Latency of one variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatencyEntry {
    pub variant: Variant,
    /// The default (fast) forward path.
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    pub iters: usize,
    pub parameters: usize,
    /// With [`BenchArgs::reference`]: the reference path (`forward_reference`), timed in the same
    /// run with its iterations interleaved with the fast path's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_median_ms: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_min_ms: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_max_ms: Option<f64>,
    /// median(fast) / median(reference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fast_over_reference: Option<f64>,
    /// With [`BenchArgs::stages`]: (stage, reference median ms, fast median ms) for the front end, the
    /// encoder and the decoder with the head, from separately timed passes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stages: Vec<(String, f64, f64)>,
    /// Multiply-adds of one forward (fast path) by stage: front end, encoder, decoder with the head.
    #[serde(default)]
    pub macs_by_stage: [u64; 3],
}

impl LatencyEntry {
    /// Multiply-adds of one forward.
    pub fn macs(&self) -> u64 {
        self.macs_by_stage.iter().sum()
    }

    /// Achieved GFLOP/s of the forward (2 flops a multiply-add) at its median time.
    pub fn gflops(&self) -> f64 {
        2.0 * self.macs() as f64 / (self.median_ms * 1e-3) / 1e9
    }
}

/// The machine's single-precision peak as libtorch reaches it, measured by its two dense kernels:
/// a matrix product (MKL's GEMM on x86-64) and a 3x3 convolution in channels-last memory (oneDNN,
/// which the networks' convolutions run on). They differ by machine: MKL picks its AVX-512 code
/// only on Intel CPUs, oneDNN on AMD ones too, so on an AVX-512 AMD CPU the convolution reaches
/// about twice the product's GFLOP/s and a network's layers can run above the GEMM figure.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MeasuredPeak {
    /// Median GFLOP/s of a 2048 x 2048 by 2048 x 2048 float32 product.
    pub matmul_gflops: f64,
    /// Median GFLOP/s of a 3x3 convolution, 256 to 256 channels at 56 x 76 (the decoder's 1/8
    /// level at 448x608), channels-last, no_grad.
    pub conv_gflops: f64,
}

impl MeasuredPeak {
    /// The larger of the two: the figure "of peak" percentages are taken of.
    pub fn best(&self) -> f64 {
        self.matmul_gflops.max(self.conv_gflops)
    }
}

/// [`MeasuredPeak`] on `device` with the current thread count, median of `iters` runs of each
/// kernel after two warm-up runs.
pub fn measured_peak(iters: usize, device: Device) -> MeasuredPeak {
    let median_secs = |f: &dyn Fn() -> Tensor| {
        let mut times = Vec::with_capacity(iters);
        for i in 0..iters + 2 {
            let start = Instant::now();
            let y = f();
            crate::host::synchronize(device);
            std::hint::black_box(&y);
            if i >= 2 {
                times.push(start.elapsed().as_secs_f64());
            }
        }
        median(&mut times)
    };
    let _guard = tch::no_grad_guard();
    let n = 2048i64;
    let a = Tensor::randn([n, n], (Kind::Float, device));
    let b = Tensor::randn([n, n], (Kind::Float, device));
    let matmul_gflops = 2.0 * (n as f64).powi(3) / median_secs(&|| a.matmul(&b)) / 1e9;
    let (c, h, w) = (256i64, 56i64, 76i64);
    let x = crate::layers::channels_last(&Tensor::randn([1, c, h, w], (Kind::Float, device)));
    let k = Tensor::randn([c, c, 3, 3], (Kind::Float, device));
    let conv = || x.conv2d(&k, None::<Tensor>, [1, 1], [1, 1], [1, 1], 1);
    let conv_gflops = 2.0 * (c * c * 9 * h * w) as f64 / median_secs(&conv) / 1e9;
    MeasuredPeak { matmul_gflops, conv_gflops }
}

/// Forward latency (batch 1, no_grad, after warm-up) of several variants in one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub height: i64,
    pub width: i64,
    pub device: String,
    pub threads: i32,
    pub warmup: usize,
    pub entries: Vec<LatencyEntry>,
    /// median(P+L+M+R) / median(P) when both ran (paper: 32.19 / 15.46 = 2.08 on a TITAN V).
    pub ratio_struct_mdc_over_kbnet: Option<f64>,
    /// [`measured_peak`] in the same run, threads and device.
    #[serde(default)]
    pub peak: MeasuredPeak,
}

/// Synthetic inputs of the right kind for a variant: an image, sparse (about 0.5 % of pixels) or mesh
/// depth (a filled region), its validity, and VOID-like intrinsics scaled to the size.
pub fn synthetic_inputs(variant: Variant, height: i64, width: i64, device: Device) -> (Tensor, Tensor, Tensor, Tensor) {
    let opts = (Kind::Float, device);
    let image = Tensor::rand([1, 3, height, width], opts);
    let depth_values = Tensor::rand([1, 1, height, width], opts) * 4.0 + 0.5;
    let validity = if variant.uses_mesh_depth() {
        // Mesh depth covers the convex hull of the features: here everything but a border band.
        let m = Tensor::zeros([1, 1, height, width], opts);
        let (bh, bw) = (height / 8, width / 8);
        let _ = m.narrow(2, bh, height - 2 * bh).narrow(3, bw, width - 2 * bw).fill_(1.0);
        m
    } else {
        Tensor::rand([1, 1, height, width], opts).lt(0.005).to_kind(Kind::Float)
    };
    let depth = depth_values * &validity;
    let (fx, fy, cx, cy) = (514.638 * width as f64 / 640.0, 518.858 * height as f64 / 480.0, width as f64 / 2.0, height as f64 / 2.0);
    let k = Tensor::from_slice(&[fx as f32, 0.0, cx as f32, 0.0, fy as f32, cy as f32, 0.0, 0.0, 1.0]).view([1, 3, 3]).to_device(device);
    (image, depth, validity, k)
}

/// Times `iters` forward passes (after `warmup` untimed ones) of freshly initialised networks of
/// each variant at `height` x `width`, batch 1, under no_grad, all in one run so they can be compared.
pub fn bench_latency_with(
    variants: &[Variant],
    height: i64,
    width: i64,
    iters: usize,
    warmup: usize,
    device: Device,
) -> Result<BenchReport, ModelError> {
    let networks: Vec<(ModelConfig, Option<std::path::PathBuf>)> = variants.iter().map(|&v| (ModelConfig::for_variant(v), None)).collect();
    bench_paths(&networks, height, width, iters, warmup, device, false, false)
}

fn min_max(v: &[f64]) -> (f64, f64) {
    (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(0.0, f64::max))
}

/// [`bench_latency_with`], with the reference path timed too when `reference` (each iteration runs
/// both paths, alternating which goes first, so a change of machine load hits both alike) and the
/// per-stage split of both paths when `stages`.
#[allow(clippy::too_many_arguments)]
fn bench_paths(
    networks: &[(ModelConfig, Option<std::path::PathBuf>)],
    height: i64,
    width: i64,
    iters: usize,
    warmup: usize,
    device: Device,
    reference: bool,
    stages: bool,
) -> Result<BenchReport, ModelError> {
    if iters == 0 {
        return Err(ModelError::InvalidConfig("bench: iters must be at least 1".into()));
    }
    let mut entries = Vec::with_capacity(networks.len());
    for (cfg, checkpoint) in networks {
        let variant = cfg.variant;
        let mut vs = VarStore::new(device);
        let model = DepthCompletionModel::try_new(&vs.root(), cfg)?;
        if let Some(c) = checkpoint {
            crate::checkpoint::load_var_store_checked(&mut vs, &crate::checkpoint::weights_path(c)?, variant.name())?;
        }
        let (image, depth, validity, k) = synthetic_inputs(variant, height, width, device);
        crate::model::check_inputs(&image, &depth, &validity, &k)?;
        let run = |path: ForwardPath| {
            let start = Instant::now();
            let _out = model.forward_with(path, &image, &depth, &validity, &k);
            // CUDA runs the forward asynchronously: the clock is read once it is done.
            crate::host::synchronize(device);
            start.elapsed().as_secs_f64() * 1e3
        };
        let mut fast = Vec::with_capacity(iters);
        let mut slow = Vec::with_capacity(iters);
        let mut staged: [[Vec<f64>; 3]; 2] = Default::default();
        tch::no_grad(|| {
            for i in 0..warmup + iters {
                let order: &[ForwardPath] = match (reference, i % 2) {
                    (false, _) => &[ForwardPath::Fast],
                    (true, 0) => &[ForwardPath::Reference, ForwardPath::Fast],
                    (true, _) => &[ForwardPath::Fast, ForwardPath::Reference],
                };
                for &path in order {
                    let t = run(path);
                    if i >= warmup {
                        match path {
                            ForwardPath::Fast => fast.push(t),
                            ForwardPath::Reference => slow.push(t),
                        }
                    }
                }
            }
            if stages {
                for _ in 0..iters {
                    for (j, path) in [ForwardPath::Reference, ForwardPath::Fast].into_iter().enumerate() {
                        let (_, t) = model.forward_staged(path, &image, &depth, &validity, &k);
                        for (s, v) in t.into_iter().enumerate() {
                            staged[j][s].push(v);
                        }
                    }
                }
            }
        });
        let parameters = vs.trainable_variables().iter().map(|t| t.numel()).sum();
        let macs_by_stage = model.macs_by_stage(&image, &depth, &validity, &k);
        let (min_ms, max_ms) = min_max(&fast);
        let median_ms = median(&mut fast);
        let (reference_median_ms, reference_min_ms, reference_max_ms, fast_over_reference) = if reference {
            let (lo, hi) = min_max(&slow);
            let m = median(&mut slow);
            (Some(m), Some(lo), Some(hi), Some(median_ms / m))
        } else {
            (None, None, None, None)
        };
        let stages = if stages {
            let names = ["front end", "encoder", "decoder + head"];
            let [mut r, mut f] = staged;
            (0..3).map(|s| (names[s].to_string(), median(&mut r[s]), median(&mut f[s]))).collect()
        } else {
            Vec::new()
        };
        entries.push(LatencyEntry {
            variant,
            median_ms,
            min_ms,
            max_ms,
            iters,
            parameters,
            reference_median_ms,
            reference_min_ms,
            reference_max_ms,
            fast_over_reference,
            stages,
            macs_by_stage,
        });
    }
    let find = |v: Variant| entries.iter().find(|e| e.variant == v).map(|e| e.median_ms);
    let ratio = match (find(Variant::PLMR), find(Variant::P)) {
        (Some(s), Some(k)) if k > 0.0 => Some(s / k),
        _ => None,
    };
    Ok(BenchReport {
        height,
        width,
        device: device_name(device),
        threads: tch::get_num_threads(),
        warmup,
        entries,
        ratio_struct_mdc_over_kbnet: ratio,
        peak: measured_peak(iters.max(5), device),
    })
}

/// [`bench_latency_with`] with 2 warm-up passes.
pub fn bench_latency(variants: &[Variant], height: i64, width: i64, iters: usize, device: Device) -> Result<BenchReport, ModelError> {
    bench_latency_with(variants, height, width, iters, 2, device)
}

/// Arguments for `cargo xtask bench models` (a thin clap wrapper can deserialize or build this).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchArgs {
    pub variants: Vec<Variant>,
    pub height: i64,
    pub width: i64,
    pub iters: usize,
    pub warmup: usize,
    /// "cpu" | "cuda" | "cuda:N".
    pub device: String,
    /// libtorch intra-op threads (None: libtorch's default).
    pub threads: Option<i32>,
    /// Time the reference forward path too, interleaved with the fast one.
    #[serde(default)]
    pub reference: bool,
    /// Time the front end, encoder and decoder of both paths separately.
    #[serde(default)]
    pub stages: bool,
    /// Checkpoint folders (ours or imported) to time instead of the paper configuration of
    /// `variants`: each with its own widths and weights.
    #[serde(default)]
    pub checkpoints: Vec<std::path::PathBuf>,
}

impl Default for BenchArgs {
    fn default() -> Self {
        BenchArgs {
            variants: vec![Variant::P, Variant::PLMR],
            height: 448,
            width: 608,
            iters: 10,
            warmup: 2,
            device: "cpu".into(),
            threads: None,
            reference: false,
            stages: false,
            checkpoints: Vec::new(),
        }
    }
}

/// Runs the benchmark described by `args`.
pub fn run_bench(args: &BenchArgs) -> Result<BenchReport, ModelError> {
    let device = crate::config::parse_device(&args.device)?;
    if let Some(t) = args.threads {
        if t < 1 {
            return Err(ModelError::InvalidConfig(format!("bench: threads {t} must be at least 1")));
        }
        tch::set_num_threads(t);
    }
    let networks: Vec<(ModelConfig, Option<std::path::PathBuf>)> = if args.checkpoints.is_empty() {
        args.variants.iter().map(|&v| (ModelConfig::for_variant(v), None)).collect()
    } else {
        args.checkpoints
            .iter()
            .map(|c| crate::checkpoint::read_checkpoint_config(c).map(|cfg| (cfg, Some(c.clone()))))
            .collect::<Result<_, _>>()?
    };
    bench_paths(&networks, args.height, args.width, args.iters, args.warmup, device, args.reference, args.stages)
}
