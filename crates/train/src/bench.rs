//! `structmdc bench train`: the time of one training step ([`Trainer::train_step`]: the depth
//! network, the pose network on each neighbour, the loss, backward, Adam) per variant, split into
//! forward, backward and optimiser, with the process's peak memory, on a synthetic batch (a textured
//! plane seen by a panning camera, 150 features and, for the mesh variants, a mesh depth over 90% of
//! the frame). The step is the authors' loop as `configs/void-authors.json` sets it (their weights,
//! one pose pass per neighbour, paper widths); data loading is not timed (it runs beside training).

use std::time::Instant;

use structmdc_features::median;
use structmdc_models::Variant;
use structmdc_support::{peak_rss_mib, reset_peak_rss};

use crate::config::{ModelSize, PosePairs, TrainConfig};
use crate::data::PreparedData;
use crate::error::Result;
use crate::loader::Batch;
use crate::train::Trainer;

/// What to time.
#[derive(Debug, Clone)]
pub struct TrainBenchArgs {
    pub variants: Vec<Variant>,
    pub batch_size: usize,
    pub height: u32,
    pub width: u32,
    /// Timed steps per variant, after `warmup` untimed ones.
    pub iters: usize,
    pub warmup: usize,
    pub threads: Option<usize>,
    pub device: String,
    pub model_size: ModelSize,
}

/// One variant's step: medians over the timed steps, milliseconds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrainBenchRow {
    pub variant: String,
    pub step_ms: f64,
    pub forward_ms: f64,
    pub backward_ms: f64,
    pub optimiser_ms: f64,
    /// Trainable parameters of the depth and the pose network.
    pub parameters: i64,
    /// Peak resident memory while this variant was built and stepped (MiB); `None` where the
    /// system cannot reset the peak between variants or does not report it.
    pub peak_rss_mib: Option<f64>,
    /// Multiply-adds of the step's forward: the depth network and both pose passes
    /// (`structmdc_models::macs`; the loss's elementwise work is not counted).
    pub forward_macs: u64,
}

impl TrainBenchRow {
    /// Achieved GFLOP/s of the step, counting its backward as twice its forward (a convolution's
    /// input gradient and weight gradient each cost its forward), 2 flops a multiply-add.
    pub fn step_gflops(&self) -> f64 {
        2.0 * 3.0 * self.forward_macs as f64 / (self.step_ms * 1e-3) / 1e9
    }
}

/// The training configuration a benchmark step runs under: `configs/void-authors.json`'s loop.
pub fn bench_config(args: &TrainBenchArgs, variant: Variant) -> Result<TrainConfig> {
    let text = serde_json::json!({
        "comment": "structmdc bench train: the authors' VOID loop (train_void.sh)",
        "data": "",
        "variant": variant.name(),
        "model_size": match args.model_size { ModelSize::Paper => "paper", ModelSize::Tiny => "tiny" },
        "steps": (args.iters + args.warmup) as u64,
        "batch_size": args.batch_size,
        "crop": [args.height, args.width],
        "lr_schedule": [[0.0, 1e-4]],
        "schedule_unit": "steps",
        "loss": {"weights": {"w_p": 1.0, "w_s": 2.0, "w_l": 2.0, "w_1": 0.15, "w_2": 0.95}},
        "pose_pairs": "separate",
        "checkpoint_every": 0,
        "validate_every": 0,
        "seed": 0,
        "threads": args.threads,
        "device": args.device,
        "progress": false,
    });
    let cfg: TrainConfig = serde_json::from_value(text).map_err(|e| crate::TrainError::Config(format!("bench train: {e}")))?;
    debug_assert_eq!(cfg.pose_pairs, PosePairs::Separate);
    cfg.validate()?;
    Ok(cfg)
}

/// A synthetic batch for `variant` (deterministic).
pub fn synthetic_batch(variant: Variant, batch_size: usize, height: u32, width: u32) -> Batch {
    let (w, h) = (width as usize, height as usize);
    let plane = |x: usize, y: usize| (1.0 / (0.3 + 0.6 * x as f64 / w as f64 + 0.4 * y as f64 / h as f64)) as f32;
    let texture = |x: f64, y: f64, c: usize| {
        let c = c as f64;
        (0.5 + 0.3 * (x / (5.0 + c)).sin() * (y / (7.0 + 2.0 * c)).cos() + 0.15 * ((x + 2.0 * y) / 11.0).sin()) as f32
    };
    let image = |shift: f64| -> Vec<f32> {
        let mut v = Vec::with_capacity(batch_size * 3 * w * h);
        for b in 0..batch_size {
            for c in 0..3 {
                for y in 0..h {
                    for x in 0..w {
                        v.push(texture(x as f64 + shift + 13.0 * b as f64, y as f64, c));
                    }
                }
            }
        }
        v
    };
    // 150 features on a grid, and the mesh's hull: the central 95% of each side.
    let (gx, gy) = (15usize, 10usize);
    let is_feature = |x: usize, y: usize| {
        let (sx, sy) = (w / (gx + 1), h / (gy + 1));
        x % sx == sx / 2 && y % sy == sy / 2 && x / sx < gx && y / sy < gy
    };
    let in_hull = |x: usize, y: usize| x >= w / 40 && x < w - w / 40 && y >= h / 40 && y < h - h / 40;
    let mut sparse_depth = Vec::with_capacity(batch_size * w * h);
    let mut sparse_validity = Vec::with_capacity(batch_size * w * h);
    let mut mesh = Vec::with_capacity(batch_size * w * h);
    let mut mesh_mask = Vec::with_capacity(batch_size * w * h);
    for _ in 0..batch_size {
        for y in 0..h {
            for x in 0..w {
                let f = is_feature(x, y);
                sparse_depth.push(if f { plane(x, y) } else { 0.0 });
                sparse_validity.push(f32::from(u8::from(f)));
                let m = in_hull(x, y);
                mesh.push(if m { plane(x, y) } else { 0.0 });
                mesh_mask.push(f32::from(u8::from(m)));
            }
        }
    }
    let (input_depth, input_validity) =
        if variant.uses_mesh_depth() { (mesh, mesh_mask) } else { (sparse_depth.clone(), sparse_validity.clone()) };
    let f = 0.8 * width as f32;
    let k_one = [f, 0.0, width as f32 / 2.0, 0.0, f, height as f32 / 2.0, 0.0, 0.0, 1.0];
    let features = gx * gy * batch_size;
    Batch {
        index: 0,
        batch_size,
        height,
        width,
        image: image(0.0),
        image_prev: image(-3.0),
        image_next: image(3.0),
        input_depth,
        input_validity,
        sparse_depth,
        sparse_validity,
        k: k_one.iter().copied().cycle().take(9 * batch_size).collect(),
        ground_truth: Vec::new(),
        true_poses: Vec::new(),
        pose_frames: Vec::new(),
        pose_frame_size: [0, 0],
        features_kept: features,
        features_removed: 0,
        build_seconds: 0.0,
    }
}

/// Times every variant of `args` in turn, in this process.
pub fn run_train_bench(args: &TrainBenchArgs) -> Result<Vec<TrainBenchRow>> {
    let mut rows = Vec::new();
    for &variant in &args.variants {
        let can_reset = reset_peak_rss();
        let cfg = bench_config(args, variant)?;
        let mut trainer = Trainer::with_data(&cfg, PreparedData::default())?;
        let batch = synthetic_batch(variant, args.batch_size, args.height, args.width);
        let (_, parameters) = trainer.adam.sizes();
        let mut times = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
        let mut forward_macs = 0;
        for i in 0..args.warmup + args.iters {
            let start = Instant::now();
            let (record, macs) = structmdc_models::macs::count_macs(|| trainer.train_step(&batch, start));
            let record = record?;
            forward_macs = macs;
            let step_s = start.elapsed().as_secs_f64();
            if i >= args.warmup {
                let t = &record.time;
                for (v, s) in times.iter_mut().zip([step_s, t.forward_s, t.backward_s, t.optimizer_s]) {
                    v.push(s * 1e3);
                }
            }
        }
        let [mut step, mut forward, mut backward, mut optimiser] = times;
        rows.push(TrainBenchRow {
            variant: variant.name().to_string(),
            step_ms: median(&mut step),
            forward_ms: median(&mut forward),
            backward_ms: median(&mut backward),
            optimiser_ms: median(&mut optimiser),
            parameters,
            peak_rss_mib: if can_reset { peak_rss_mib() } else { None },
            forward_macs,
        });
    }
    Ok(rows)
}

/// The step's parts timed apart (medians, milliseconds): where a step's time goes.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StepParts {
    pub variant: String,
    /// The depth network: forward, and backward of its output's sum.
    pub depth_forward_ms: f64,
    pub depth_backward_ms: f64,
    /// Both pose passes: forward, and backward of their sum.
    pub pose_forward_ms: f64,
    pub pose_backward_ms: f64,
    /// The loss on a depth map and poses that require gradients (no network): forward, backward.
    pub loss_forward_ms: f64,
    pub loss_backward_ms: f64,
    /// Multiply-adds of the depth network's forward and of both pose passes.
    pub depth_macs: u64,
    pub pose_macs: u64,
}

/// Times the depth network, the pose network and the loss of a step separately, each forward and
/// backward (the same networks, inputs and loss as [`run_train_bench`]'s step).
pub fn time_step_parts(args: &TrainBenchArgs) -> Result<Vec<StepParts>> {
    let mut rows = Vec::new();
    for &variant in &args.variants {
        let cfg = bench_config(args, variant)?;
        let trainer = Trainer::with_data(&cfg, PreparedData::default())?;
        let batch = synthetic_batch(variant, args.batch_size, args.height, args.width);
        let t = batch.to_tensors(trainer.device, cfg.precision.kind());
        let sync = || structmdc_models::host::synchronize(trainer.device);
        let mut ms = [(); 6].map(|_| Vec::new());
        let (mut depth_macs, mut pose_macs) = (0, 0);
        for i in 0..args.warmup + args.iters {
            let mut lap = [0.0; 6];
            let clock = Instant::now();
            let validity = structmdc_infer::network_validity(&trainer.input, &t.input_depth, &t.input_validity)?;
            let (depth, macs) = structmdc_models::macs::count_macs(|| trainer.model.try_forward(&t.image, &t.input_depth, &validity, &t.k));
            let depth = depth?;
            depth_macs = macs;
            sync();
            lap[0] = clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            depth.sum(depth.kind()).backward();
            sync();
            lap[1] = clock.elapsed().as_secs_f64();

            let clock = Instant::now();
            let ((prev, next), macs) = structmdc_models::macs::count_macs(|| {
                (trainer.pose.forward_t(&t.image, &t.image_prev, true), trainer.pose.forward_t(&t.image, &t.image_next, true))
            });
            pose_macs = macs;
            sync();
            lap[2] = clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            (prev.sum(prev.kind()) + next.sum(next.kind())).backward();
            sync();
            lap[3] = clock.elapsed().as_secs_f64();

            // The loss alone: leaves in place of the networks' outputs.
            let depth = depth.detach().set_requires_grad(true);
            let (prev, next) = (prev.detach().set_requires_grad(true), next.detach().set_requires_grad(true));
            let clock = Instant::now();
            let terms = crate::train::unsupervised_objective(&t, &depth, &prev, &next, &cfg.loss)?;
            sync();
            lap[4] = clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            terms.total.backward();
            sync();
            lap[5] = clock.elapsed().as_secs_f64();
            if i >= args.warmup {
                for (v, s) in ms.iter_mut().zip(lap) {
                    v.push(s * 1e3);
                }
            }
        }
        let [mut a, mut b, mut c, mut d, mut e, mut f] = ms;
        rows.push(StepParts {
            variant: variant.name().to_string(),
            depth_forward_ms: median(&mut a),
            depth_backward_ms: median(&mut b),
            pose_forward_ms: median(&mut c),
            pose_backward_ms: median(&mut d),
            loss_forward_ms: median(&mut e),
            loss_backward_ms: median(&mut f),
            depth_macs,
            pose_macs,
        });
    }
    Ok(rows)
}
