//! The triplet loader: worker threads build batches ahead of the training thread.
//!
//! Determinism: batch `i` is a pure function of `(seed, i)`. Sample `j = i * B + b` of the stream
//! is triplet `perm_e[j mod n]` of epoch `e = j / n` (a fresh permutation per epoch, seeded by
//! `(seed, e)`), and its crop and feature removal draw from a generator seeded by `(seed, j)`.
//! So the loader's whole "RNG state" is the next batch index: resuming at step `s` restarts the
//! stream at batch `s`, and any number of workers gives the same batches.
//!
//! Flow control: the training thread hands out batch indices through a bounded job channel
//! (`prefetch` of them in flight at most), workers send finished batches back, and the training
//! thread reorders them (they may finish out of order). Batches travel as plain `Vec<f32>`;
//! tensors are built on the training thread (tch tensors are not `Send`-friendly).

use std::collections::BTreeMap;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use rand::seq::SliceRandom;
use tch::{Device, Tensor};

use crate::config::AugmentConfig;
use crate::data::{load_ground_truth_crop, load_sample, PreparedData, Sample};
use crate::error::{Result, TrainError};
use structmdc_features::layout::FileKind;
use structmdc_infer::InputSpec;
use structmdc_support::rng_for;

const PERMUTATION_TAG: u64 = 0x7065_726d;
const SAMPLE_TAG: u64 = 0x7361_6d70;

/// A batch as plain arrays (`[B, C, h, w]` row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    pub index: u64,
    pub batch_size: usize,
    pub height: u32,
    pub width: u32,
    pub image: Vec<f32>,
    pub image_prev: Vec<f32>,
    pub image_next: Vec<f32>,
    pub input_depth: Vec<f32>,
    pub input_validity: Vec<f32>,
    pub sparse_depth: Vec<f32>,
    pub sparse_validity: Vec<f32>,
    pub k: Vec<f32>,
    /// `[B, 1, h, w]` ground-truth depth of the target frames (metres, 0 = none); empty unless
    /// [`LoaderSpec::ground_truth`].
    pub ground_truth: Vec<f32>,
    /// `[B, 2, 4, 4]` true relative poses `T_{t-k <- t}`, `T_{t+k <- t}` (row-major); empty unless
    /// [`LoaderSpec::true_poses`].
    pub true_poses: Vec<f32>,
    /// `[B, 3, 3, H, W]`: the whole frames I_t, I_{t-k}, I_{t+k} for the pose network, `H x W` =
    /// `pose_frame_size`; empty unless [`LoaderSpec::pose_full_frames`].
    pub pose_frames: Vec<f32>,
    /// `[height, width]` of `pose_frames`.
    pub pose_frame_size: [u32; 2],
    /// Features the network saw, summed over the batch, and those removed by augmentation.
    pub features_kept: usize,
    pub features_removed: usize,
    /// Seconds a worker spent building the batch.
    pub build_seconds: f64,
}

/// The batch on a device.
#[derive(Debug)]
pub struct BatchTensors {
    pub image: Tensor,
    pub image_prev: Tensor,
    pub image_next: Tensor,
    pub input_depth: Tensor,
    pub input_validity: Tensor,
    pub sparse_depth: Tensor,
    pub sparse_validity: Tensor,
    pub k: Tensor,
    /// Present when the batch carries ground truth.
    pub ground_truth: Option<Tensor>,
    /// `[B, 4, 4]` true relative poses to the previous and the next frame, when the batch carries them.
    pub true_poses: Option<(Tensor, Tensor)>,
    /// `[B, 3, H, W]` each: the whole frames I_t, I_{t-k}, I_{t+k}, when the pose network takes them.
    pub pose_frames: Option<[Tensor; 3]>,
}

impl Batch {
    /// The batch's tensors on `device` (through [`host_to_device`]: on CUDA the copies do not
    /// block the training thread).
    /// `kind`: the networks' (float32, or float64 under `precision: float64`).
    pub fn to_tensors(&self, device: Device, kind: tch::Kind) -> BatchTensors {
        let (b, h, w) = (self.batch_size as i64, self.height as i64, self.width as i64);
        let t = |v: &[f32], c: i64| host_to_device(Tensor::from_slice(v).view([b, c, h, w]).to_kind(kind), device);
        BatchTensors {
            image: t(&self.image, 3),
            image_prev: t(&self.image_prev, 3),
            image_next: t(&self.image_next, 3),
            input_depth: t(&self.input_depth, 1),
            input_validity: t(&self.input_validity, 1),
            sparse_depth: t(&self.sparse_depth, 1),
            sparse_validity: t(&self.sparse_validity, 1),
            k: host_to_device(Tensor::from_slice(&self.k).view([b, 3, 3]).to_kind(kind), device),
            ground_truth: (!self.ground_truth.is_empty()).then(|| t(&self.ground_truth, 1)),
            true_poses: (!self.true_poses.is_empty()).then(|| {
                let all = host_to_device(Tensor::from_slice(&self.true_poses).view([b, 2, 4, 4]).to_kind(kind), device);
                (all.select(1, 0), all.select(1, 1))
            }),
            pose_frames: (!self.pose_frames.is_empty()).then(|| {
                let [fh, fw] = self.pose_frame_size.map(i64::from);
                let all = host_to_device(Tensor::from_slice(&self.pose_frames).view([b, 3, 3, fh, fw]).to_kind(kind), device);
                [0, 1, 2].map(|i| all.select(1, i))
            }),
        }
    }
}

/// A tensor in host memory moved to `device`. On CUDA it is first copied into page-locked memory,
/// from which the device copies it by DMA while the host goes on (`non_blocking`): the training
/// thread queues the forward pass behind the copy instead of waiting for it (libtorch keeps the
/// page-locked block until the copy is done). Should pinning fail (page-locked memory is scarce),
/// the ordinary, blocking copy. On the CPU the tensor is returned as it is.
pub fn host_to_device(t: Tensor, device: Device) -> Tensor {
    match device {
        // `_pin_memory`: tch always passes `pin_memory` a device, an argument libtorch 2.11 deprecates with a warning.
        Device::Cuda(_) => match t.f_internal_pin_memory(device) {
            Ok(pinned) => pinned.to_device_(device, pinned.kind(), true, false),
            Err(_) => t.to_device(device),
        },
        _ => t.to_device(device),
    }
}

/// What the workers need to build batches.
#[derive(Debug, Clone)]
pub struct LoaderSpec {
    pub data: Arc<PreparedData>,
    pub batch_size: usize,
    /// `[height, width]`.
    pub crop: [u32; 2],
    pub input: InputSpec,
    pub augment: AugmentConfig,
    pub seed: u64,
    /// Also deliver the target frames' cropped ground truth (ground-truth supervision). Reading it
    /// draws no random numbers: crops and augmentation are those of a run without it.
    pub ground_truth: bool,
    /// Also deliver each triplet's true relative poses (`absolute_pose/`; [`crate::config::PoseSource`]).
    pub true_poses: bool,
    /// Also deliver the triplet's whole frames for the pose network ([`crate::config::PoseInput`]).
    pub pose_full_frames: bool,
}

/// Triplet index of stream sample `j`, with a one-epoch permutation cache.
struct Sampler {
    seed: u64,
    n: usize,
    epoch: Option<u64>,
    perm: Vec<usize>,
}

impl Sampler {
    fn new(seed: u64, n: usize) -> Self {
        Sampler { seed, n, epoch: None, perm: Vec::new() }
    }
    fn triplet_of(&mut self, j: u64) -> usize {
        let e = j / self.n as u64;
        if self.epoch != Some(e) {
            self.perm = (0..self.n).collect();
            self.perm.shuffle(&mut rng_for(&[self.seed, PERMUTATION_TAG, e]));
            self.epoch = Some(e);
        }
        self.perm[(j % self.n as u64) as usize]
    }
}

/// Builds batch `index` (a pure function of the spec and the index).
pub fn build_batch(spec: &LoaderSpec, index: u64) -> Result<Batch> {
    let mut sampler = Sampler::new(spec.seed, spec.data.triplets.len());
    build_batch_with(spec, index, &mut sampler)
}

fn build_batch_with(spec: &LoaderSpec, index: u64, sampler: &mut Sampler) -> Result<Batch> {
    let start = Instant::now();
    if spec.data.triplets.is_empty() {
        return Err(TrainError::data(&spec.data.root, "train_triplets.txt lists no triplets"));
    }
    let [h, w] = spec.crop;
    let mut batch = Batch {
        index,
        batch_size: spec.batch_size,
        height: h,
        width: w,
        image: Vec::new(),
        image_prev: Vec::new(),
        image_next: Vec::new(),
        input_depth: Vec::new(),
        input_validity: Vec::new(),
        sparse_depth: Vec::new(),
        sparse_validity: Vec::new(),
        k: Vec::new(),
        ground_truth: Vec::new(),
        true_poses: Vec::new(),
        pose_frames: Vec::new(),
        pose_frame_size: [0, 0],
        features_kept: 0,
        features_removed: 0,
        build_seconds: 0.0,
    };
    for b in 0..spec.batch_size as u64 {
        let j = index * spec.batch_size as u64 + b;
        let t = &spec.data.triplets[sampler.triplet_of(j)];
        let mut rng = rng_for(&[spec.seed, SAMPLE_TAG, j]);
        let s: Sample = load_sample(&spec.data, t, spec.crop, &spec.input, &spec.augment, spec.pose_full_frames, &mut rng)?;
        batch.image.extend_from_slice(&s.image);
        batch.image_prev.extend_from_slice(&s.image_prev);
        batch.image_next.extend_from_slice(&s.image_next);
        batch.input_depth.extend_from_slice(&s.input_depth);
        batch.input_validity.extend_from_slice(&s.input_validity);
        batch.sparse_depth.extend_from_slice(&s.sparse_depth);
        batch.sparse_validity.extend_from_slice(&s.sparse_validity);
        batch.k.extend_from_slice(&s.k);
        if spec.ground_truth {
            let path = t.target.path(&spec.data.root, FileKind::Image);
            let (w, h) = image::image_dimensions(&path).map_err(|e| TrainError::data(&path, e.to_string()))?;
            batch.ground_truth.extend(load_ground_truth_crop(&spec.data, &t.target, &s.crop, w, h)?);
        }
        if spec.true_poses {
            let pose = |f: &structmdc_features::PreparedFrame| {
                let path = f.path(&spec.data.root, FileKind::AbsolutePose);
                structmdc_features::read_pose(&path).map_err(TrainError::from)
            };
            let target = pose(&t.target)?;
            for source in [&t.prev, &t.next] {
                // T_{source <- target}, row-major: the matrix the diagnostics score the pose net against.
                let m = crate::diagnostics::true_relative_pose(&target, &pose(source)?);
                batch.true_poses.extend(m.iter().flatten().map(|&v| v as f32));
            }
        }
        if let Some((size, frames)) = &s.whole_frames {
            let size = *size;
            if b > 0 && size != batch.pose_frame_size {
                let path = t.target.path(&spec.data.root, FileKind::Image);
                return Err(TrainError::data(
                    &path,
                    format!(
                        "is {}x{}, the batch's other frames {}x{}: whole frames into the pose network need one size",
                        size[1], size[0], batch.pose_frame_size[1], batch.pose_frame_size[0]
                    ),
                ));
            }
            batch.pose_frame_size = size;
            batch.pose_frames.extend_from_slice(frames);
        }
        batch.features_kept += s.features_kept;
        batch.features_removed += s.features_removed;
    }
    batch.build_seconds = start.elapsed().as_secs_f64();
    Ok(batch)
}

/// Worker threads producing batches `start, start + 1, ...` in order.
pub struct Loader {
    jobs: Option<SyncSender<u64>>,
    results: Receiver<Result<Batch>>,
    workers: Vec<JoinHandle<()>>,
    pending: BTreeMap<u64, Result<Batch>>,
    next_to_issue: u64,
    next_to_return: u64,
}

impl Loader {
    /// Starts `threads` workers and queues the first `prefetch` batches from `start`.
    pub fn start(spec: LoaderSpec, start: u64, threads: usize, prefetch: usize) -> Self {
        let seed = spec.seed;
        let n = spec.data.triplets.len().max(1);
        Self::start_with(start, threads, prefetch, move || {
            let spec = spec.clone();
            let mut sampler = Sampler::new(seed, n);
            move |index| build_batch_with(&spec, index, &mut sampler)
        })
    }

    /// [`Loader::start`] with any batch builder: `make_builder` runs once per worker. A builder that
    /// panics fails that batch with the panic's message (the training stops with it) instead of
    /// leaving the training thread waiting for a batch that never comes.
    pub fn start_with<F, B>(start: u64, threads: usize, prefetch: usize, make_builder: F) -> Self
    where
        F: Fn() -> B + Send + Sync + 'static,
        B: FnMut(u64) -> Result<Batch> + 'static,
    {
        let prefetch = prefetch.max(1);
        let (job_tx, job_rx) = sync_channel::<u64>(prefetch);
        let (res_tx, res_rx) = sync_channel::<Result<Batch>>(prefetch);
        let job_rx = Arc::new(Mutex::new(job_rx));
        let make_builder = Arc::new(make_builder);
        let workers = (0..threads.max(1))
            .map(|_| {
                let (make_builder, job_rx, res_tx) = (Arc::clone(&make_builder), Arc::clone(&job_rx), res_tx.clone());
                std::thread::spawn(move || {
                    let mut build = make_builder();
                    loop {
                        let job = match job_rx.lock() {
                            Ok(rx) => rx.recv(),
                            Err(_) => return,
                        };
                        let Ok(index) = job else { return };
                        let batch = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| build(index))).unwrap_or_else(|panic| {
                            let message = panic
                                .downcast_ref::<String>()
                                .cloned()
                                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                                .unwrap_or_else(|| "(no message)".into());
                            Err(TrainError::Loader(format!("a loader thread panicked building batch {index}: {message}")))
                        });
                        let failed = batch.is_err();
                        if res_tx.send(batch).is_err() || failed {
                            return;
                        }
                    }
                })
            })
            .collect();
        let mut loader =
            Loader { jobs: Some(job_tx), results: res_rx, workers, pending: BTreeMap::new(), next_to_issue: start, next_to_return: start };
        for _ in 0..prefetch {
            loader.issue();
        }
        loader
    }

    fn issue(&mut self) {
        if let Some(tx) = &self.jobs {
            // Never blocks: at most `prefetch` jobs are outstanding.
            if tx.send(self.next_to_issue).is_ok() {
                self.next_to_issue += 1;
            }
        }
    }

    /// The next batch in order (blocks until it is ready).
    pub fn next_batch(&mut self) -> Result<Batch> {
        let want = self.next_to_return;
        let batch = loop {
            if let Some(b) = self.pending.remove(&want) {
                break b;
            }
            let b = self.results.recv().map_err(|_| TrainError::Loader("all loader threads stopped".into()))?;
            let index = match &b {
                Ok(b) => b.index,
                // An error is reported when its turn comes; errors carry no index, so report at once.
                Err(_) => break b,
            };
            self.pending.insert(index, b);
        };
        self.next_to_return += 1;
        self.issue();
        batch
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        self.jobs = None;
        // Drain so that no worker stays blocked on a full result channel.
        while self.results.try_recv().is_ok() {}
        for w in self.workers.drain(..) {
            // Workers may be mid-batch; drain again while waiting for them.
            while !w.is_finished() {
                while self.results.try_recv().is_ok() {}
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn empty_batch(index: u64) -> Batch {
        Batch {
            index,
            batch_size: 0,
            height: 0,
            width: 0,
            image: vec![],
            image_prev: vec![],
            image_next: vec![],
            input_depth: vec![],
            input_validity: vec![],
            sparse_depth: vec![],
            sparse_validity: vec![],
            k: vec![],
            ground_truth: vec![],
            true_poses: vec![],
            pose_frames: vec![],
            pose_frame_size: [0, 0],
            features_kept: 0,
            features_removed: 0,
            build_seconds: 0.0,
        }
    }

    #[test]
    fn a_panicking_worker_fails_the_batch_instead_of_hanging() {
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut loader = Loader::start_with(0, 2, 2, || {
                |i: u64| {
                    if i == 2 {
                        panic!("bad frame in batch two");
                    }
                    Ok(empty_batch(i))
                }
            });
            let got: Vec<std::result::Result<u64, String>> =
                (0..3).map(|_| loader.next_batch().map(|b| b.index).map_err(|e| e.to_string())).collect();
            let _ = done_tx.send(got);
        });
        let got = done_rx.recv_timeout(std::time::Duration::from_secs(20)).expect("the loader hung after a worker panic");
        assert_eq!(got[0], Ok(0));
        assert_eq!(got[1], Ok(1));
        let e = got[2].clone().unwrap_err();
        assert!(e.contains("panicked building batch 2") && e.contains("bad frame in batch two"), "{e}");
    }

    #[test]
    fn sampler_visits_every_triplet_once_per_epoch() {
        let mut s = Sampler::new(4, 7);
        for e in 0..3u64 {
            let mut seen: Vec<usize> = (0..7).map(|j| s.triplet_of(e * 7 + j)).collect();
            seen.sort();
            assert_eq!(seen, (0..7).collect::<Vec<_>>());
        }
        // Different epochs, different orders (with overwhelming probability for n = 7 over 3 epochs).
        let orders: Vec<Vec<usize>> = (0..3u64).map(|e| (0..7).map(|j| s.triplet_of(e * 7 + j)).collect()).collect();
        assert!(orders[0] != orders[1] || orders[1] != orders[2]);
        // Random access gives the same as sequential access.
        let mut fresh = Sampler::new(4, 7);
        assert_eq!(fresh.triplet_of(15), orders[2][1]);
    }
}
