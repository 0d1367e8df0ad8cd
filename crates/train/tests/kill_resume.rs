//! Killing a training run with SIGKILL and resuming it.
//!
//! `harness = false`: this file is its own `main`. Run plainly it is the test; with
//! `STRUCTMDC_TRAIN_CHILD=<config.json>` set it is the child that trains (re-executed from the
//! test via `current_exe`), so the kill hits a real training process mid-run.
//!
//! Checked: after the kill every listed checkpoint loads completely (no corrupt file), `latest`
//! names one of them, a resumed run starts from the latest checkpoint's step and finishes, its
//! logs hold each step exactly once, and the loss of the first step after the resume equals the
//! loss of that step in an uninterrupted run (data are a pure function of seed and step, the
//! optimiser moments are restored, and CPU libtorch with a fixed thread count is deterministic).

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use structmdc_train::{
    latest_checkpoint, list_checkpoints, read_log, run_training, verify_checkpoint, TrainConfig, TrainOverrides, TrainRecord,
};

const CHILD_ENV: &str = "STRUCTMDC_TRAIN_CHILD";

fn child(config: &Path) {
    let text = std::fs::read_to_string(config).expect("child config");
    let cfg: TrainConfig = serde_json::from_str(&text).expect("child config JSON");
    run_training(&cfg, &TrainOverrides::default()).expect("child training");
}

fn test() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 6, 80, 64);
    let steps = 10;

    // The uninterrupted reference.
    let mut reference = common::tiny_config(&data, &dir.path().join("reference"), steps, [48, 64]);
    reference.batch_size = 2;
    reference.checkpoint_every = 3;
    reference.validate_at_start = false;
    run_training(&reference, &TrainOverrides::default()).expect("reference run");
    let ref_log: Vec<TrainRecord> = read_log(&reference.out.join("train_log.jsonl"));
    assert_eq!(ref_log.len(), steps as usize);

    // The run to kill: same configuration, another folder; many steps so it is still running.
    let out = dir.path().join("killed");
    let mut cfg = reference.clone();
    cfg.out = out.clone();
    cfg.steps = Some(10_000);
    let config_path = dir.path().join("child.json");
    std::fs::write(&config_path, serde_json::to_string(&cfg).unwrap()).unwrap();
    let mut proc = Command::new(std::env::current_exe().unwrap())
        .env(CHILD_ENV, &config_path)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn child");
    let deadline = Instant::now() + Duration::from_secs(120);
    // Kill on an event, not after a sleep (a fast CPU would run past the reference's length in a
    // fixed wait): as soon as the second checkpoint is listed, so the kill lands mid-training,
    // after a checkpoint and possibly during the next save. The child checkpoints every 3 steps
    // and the reference is 10 long, so a resume from step 6 or 9 is in range; reaching step 12
    // would take 6 steps between two polls 2 ms apart, and a step here is tens of milliseconds.
    while list_checkpoints(&out).unwrap().len() < 2 {
        assert!(Instant::now() < deadline, "child wrote no checkpoint in time");
        if let Some(status) = proc.try_wait().unwrap() {
            panic!("child exited early: {status}");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    proc.kill().expect("SIGKILL"); // std's kill sends SIGKILL on Unix
    proc.wait().unwrap();

    let cps = list_checkpoints(&out).unwrap();
    assert!(cps.len() >= 2);
    for (step, path) in &cps {
        let state = verify_checkpoint(path).unwrap_or_else(|e| panic!("checkpoint {} is corrupt: {e}", path.display()));
        assert_eq!(state.step, *step);
        assert_eq!(state.next_batch, *step);
    }
    let latest = latest_checkpoint(&out).unwrap().expect("latest pointer");
    assert!(cps.iter().any(|c| c.1 == latest), "latest {} is not a listed checkpoint", latest.display());
    let resume_step = verify_checkpoint(&latest).unwrap().step;
    println!("killed after {} checkpoints; resuming from step {resume_step}", cps.len());
    assert!(resume_step < steps, "the child ran past the reference's length ({resume_step} steps)");

    // Resume up to the reference's length.
    let report = run_training(&cfg, &TrainOverrides { steps: Some(steps), resume: true, ..Default::default() }).expect("resume");
    assert_eq!(report.start_step, resume_step);
    assert_eq!(report.final_step, steps);
    let log: Vec<TrainRecord> = read_log(&out.join("train_log.jsonl"));
    assert_eq!(log.iter().map(|r| r.step).collect::<Vec<_>>(), (1..=steps).collect::<Vec<_>>(), "each step logged once");
    let first_after = report.first.expect("a step ran");
    assert_eq!(first_after.step, resume_step + 1);
    let expected = &ref_log[resume_step as usize];
    println!(
        "step {}: resumed loss {:.9}, uninterrupted loss {:.9}; final {:.9} vs {:.9}",
        first_after.step,
        first_after.loss,
        expected.loss,
        log.last().unwrap().loss,
        ref_log.last().unwrap().loss
    );
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * b.abs().max(1.0);
    assert!(close(first_after.loss, expected.loss), "next-step loss differs after resume");
    assert!(close(first_after.photometric, expected.photometric) && close(first_after.sparse, expected.sparse));
    assert!(close(log.last().unwrap().loss, ref_log.last().unwrap().loss), "final loss differs after resume");
    assert!(verify_checkpoint(&latest_checkpoint(&out).unwrap().unwrap()).unwrap().step == steps);
}

fn main() {
    if let Some(config) = std::env::var_os(CHILD_ENV) {
        child(Path::new(&config));
        return;
    }
    // `cargo test -- --list` and filters: this binary has one test.
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--list") {
        println!("kill_and_resume: test");
        return;
    }
    let start = Instant::now();
    test();
    println!("test kill_and_resume ... ok ({:.1} s)", start.elapsed().as_secs_f64());
}
