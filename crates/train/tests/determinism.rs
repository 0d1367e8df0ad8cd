//! Reproducible runs: the same configuration and seed give bit-identical weights, whether the
//! machine is idle or busy and whatever the number of loader threads (issue 17, part 5).

mod common;

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use structmdc_train::{latest_checkpoint, read_log, run_training, TrainOverrides, TrainRecord};
use tch::Tensor;

/// Every tensor of a safetensors file, by name.
fn tensors(path: &Path) -> Vec<(String, Tensor)> {
    let mut t = Tensor::read_safetensors(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    t.sort_by(|a, b| a.0.cmp(&b.0));
    t
}

fn assert_bit_identical(a: &Path, b: &Path) {
    let (ta, tb) = (tensors(a), tensors(b));
    assert_eq!(ta.iter().map(|t| &t.0).collect::<Vec<_>>(), tb.iter().map(|t| &t.0).collect::<Vec<_>>(), "{}", a.display());
    for ((name, x), (_, y)) in ta.iter().zip(&tb) {
        let (vx, vy) = (Vec::<f32>::try_from(x.flatten(0, -1)).unwrap(), Vec::<f32>::try_from(y.flatten(0, -1)).unwrap());
        let differ = vx.iter().zip(&vy).filter(|(p, q)| p.to_bits() != q.to_bits()).count();
        assert!(vx.len() == vy.len() && differ == 0, "{}: {name}: {differ} of {} values differ", a.display(), vx.len());
    }
}

/// Keeps `n` threads spinning until the guard is dropped.
struct Busy(Arc<AtomicBool>, Vec<std::thread::JoinHandle<()>>);

impl Busy {
    fn start(n: usize) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n)
            .map(|_| {
                let stop = Arc::clone(&stop);
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                    }
                })
            })
            .collect();
        Busy(stop, threads)
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
        for t in self.1.drain(..) {
            let _ = t.join();
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_weights_idle_or_busy() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 8, 96, 64);
    let steps = 4;
    let mut cfg = common::tiny_config(&data, &dir.path().join("idle"), steps, [48, 64]);
    cfg.checkpoint_every = 0;
    cfg.validate_every = 2; // validation between steps must not feed back into training
    cfg.val_max_frames = Some(1);
    run_training(&cfg, &TrainOverrides::default()).expect("idle run");

    // The second run: two spinning threads compete for the cores, and batches come from two
    // loader threads that finish in any order.
    let busy_out = dir.path().join("busy");
    let busy_cfg = structmdc_train::TrainConfig { out: busy_out.clone(), loader_threads: 2, prefetch_batches: 3, ..cfg.clone() };
    {
        let _busy = Busy::start(2);
        run_training(&busy_cfg, &TrainOverrides::default()).expect("busy run");
    }

    let (a, b) = (latest_checkpoint(&cfg.out).unwrap().unwrap(), latest_checkpoint(&busy_out).unwrap().unwrap());
    assert!(a.ends_with(format!("step-{steps}")) && b.ends_with(format!("step-{steps}")), "{a:?} {b:?}");
    let (la, lb): (Vec<TrainRecord>, Vec<TrainRecord>) =
        (read_log(&cfg.out.join("train_log.jsonl")), read_log(&busy_out.join("train_log.jsonl")));
    let losses = |l: &[TrainRecord]| l.iter().map(|r| r.loss.to_bits()).collect::<Vec<_>>();
    assert_eq!(losses(&la), losses(&lb), "the loss curves differ");
    for f in ["model.safetensors", "pose_net.safetensors"] {
        assert_bit_identical(&a.join(f), &b.join(f));
    }
}
