//! `train --resume` under another configuration: a change that shapes training is refused and
//! leaves the run folder as it was; a change that does not (more steps, a later schedule step,
//! validation and checkpoint cadence, loader threads) continues the run and is recorded in
//! `resumes.jsonl`, with `train_config.json` describing the weights; `--force` starts afresh.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use structmdc_models::Variant;
use structmdc_train::{
    latest_checkpoint, read_log, read_state, run_training, ResumeRecord, TrainConfig, TrainError, TrainOverrides, TrainRecord, CONFIG_COPY,
    RESUME_LOG, TRAIN_LOG,
};

/// `--resume`, nothing else overridden.
fn resume() -> TrainOverrides {
    TrainOverrides { resume: true, ..Default::default() }
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p);
            } else {
                files.insert(p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    files
}

fn refused_fields(e: &TrainError) -> Vec<String> {
    match e {
        TrainError::ResumeConfigChanged { changes, .. } => changes.iter().map(|c| c.field.clone()).collect(),
        other => panic!("not a refused resume: {other}"),
    }
}

fn config_copy(out: &Path) -> TrainConfig {
    serde_json::from_str(&std::fs::read_to_string(out.join(CONFIG_COPY)).unwrap()).unwrap()
}

/// A two-step run of the KBNet baseline (P) in `dir/run`: the checkpoint to resume.
fn kbnet_run(dir: &Path) -> (TrainConfig, PathBuf) {
    let data = common::prepared(dir, 1, 6, 64, 48);
    let out = dir.join("run");
    let mut cfg = common::tiny_config(&data, &out, 2, [48, 64]);
    cfg.variant = Variant::P;
    cfg.validate_at_start = false;
    run_training(&cfg, &TrainOverrides::default()).unwrap();
    (cfg, out)
}

#[test]
fn a_change_that_shapes_training_is_refused_and_the_run_folder_is_untouched() {
    tch::set_num_threads(2);
    let start = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (cfg, out) = kbnet_run(dir.path());
    let before = snapshot(&out);

    // Struct-MDC with the authors' sparse weight over the KBNet checkpoint; the longer run alone
    // would be accepted, but it does not carry the other changes through.
    let mut changed = cfg.clone();
    changed.variant = Variant::PLMR;
    changed.loss.weights.w_s = 2.0;
    changed.steps = Some(4);
    let e = run_training(&changed, &resume()).unwrap_err();
    println!("refused: {e}");
    assert_eq!(refused_fields(&e), ["variant", "loss.weights.w_s"]);
    let expected = format!(
        "cannot resume {}: its checkpoint was trained with another configuration: variant P -> P+L+M+R, loss.weights.w_s 0.6 -> 2.0 (pass --force to start afresh, or another --out)",
        out.display()
    );
    assert_eq!(e.to_string(), expected);
    assert_eq!(snapshot(&out), before, "a refused resume changed the run folder");

    // The demo's old case: MDR's rate multiplier alone (refused whatever the variant: the
    // configuration copy must say what the weights were trained with).
    let mut mdr = cfg.clone();
    mdr.mdr_lr_scale = 0.1;
    let e = run_training(&mdr, &resume()).unwrap_err();
    assert!(e.to_string().contains("mdr_lr_scale 1.0 -> 0.1"), "{e}");
    // A schedule that differs at a step already taken, a seed (batches, crops, augmentation), a
    // crop, fewer steps than the checkpoint has done.
    let mut schedule = cfg.clone();
    schedule.lr_schedule = vec![[0.0, 1e-3]];
    let e = run_training(&schedule, &resume()).unwrap_err();
    assert!(e.to_string().contains("(step 1's learning rate 0.002 -> 0.001, before the checkpoint's step 2)"), "{e}");
    let e = run_training(&cfg, &TrainOverrides { seed: Some(4), ..resume() }).unwrap_err();
    assert_eq!(refused_fields(&e), ["seed"]);
    let mut crop = cfg.clone();
    crop.crop = [48, 48];
    assert_eq!(refused_fields(&run_training(&crop, &resume()).unwrap_err()), ["crop"]);
    let e = run_training(&cfg, &TrainOverrides { steps: Some(1), ..resume() }).unwrap_err();
    assert!(e.to_string().contains("steps 2 -> 1 (the checkpoint is at step 2)"), "{e}");
    assert_eq!(snapshot(&out), before, "a refused resume changed the run folder");
    println!("refusals in {:.1} s", start.elapsed().as_secs_f64());
}

#[test]
fn more_steps_and_other_cadences_continue_the_run_and_are_recorded() {
    tch::set_num_threads(2);
    let start = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (cfg, out) = kbnet_run(dir.path());

    let mut more = cfg.clone();
    more.steps = Some(4);
    more.lr_schedule = vec![[0.0, 2e-3], [3.0, 1e-3]]; // a new step after the checkpoint's step 2
    more.checkpoint_every = 1;
    more.validate_every = 2;
    more.loader_threads = 2;
    more.prefetch_batches = 3;
    let report = run_training(&more, &resume()).unwrap();
    assert_eq!((report.start_step, report.final_step), (2, 4));
    let log: Vec<TrainRecord> = read_log(&out.join(TRAIN_LOG));
    assert_eq!(log.iter().map(|r| (r.step, r.lr)).collect::<Vec<_>>(), [(1, 2e-3), (2, 2e-3), (3, 2e-3), (4, 1e-3)]);

    let resumes: Vec<ResumeRecord> = read_log(&out.join(RESUME_LOG));
    assert_eq!(resumes.len(), 1);
    let r = &resumes[0];
    assert_eq!((r.step, r.checkpoint.as_path()), (2, Path::new("checkpoints/step-2")));
    let changes: Vec<String> = r.changes.iter().map(ToString::to_string).collect();
    println!("recorded: {}", changes.join(", "));
    assert_eq!(
        changes,
        [
            "lr_schedule [[0.0,0.002]] -> [[0.0,0.002],[3.0,0.001]]",
            "steps 2 -> 4",
            "validate_every 0 -> 2",
            "checkpoint_every 10 -> 1",
            "loader_threads 1 -> 2",
            "prefetch_batches 2 -> 3"
        ]
    );
    assert_eq!(report.resumed.as_ref(), Some(r));
    // The configuration copy and the new checkpoints describe the weights: the resumed configuration.
    assert_eq!(config_copy(&out), more);
    let latest = latest_checkpoint(&out).unwrap().unwrap();
    assert_eq!(latest, out.join("checkpoints/step-4"));
    assert_eq!(read_state(&latest).unwrap().config, more);

    // Resuming again as it is: recorded, with nothing changed.
    let again = run_training(&more, &resume()).unwrap();
    assert_eq!((again.start_step, again.final_step), (4, 4));
    let resumes: Vec<ResumeRecord> = read_log(&out.join(RESUME_LOG));
    assert_eq!(resumes.iter().map(|r| (r.step, r.changes.len())).collect::<Vec<_>>(), [(2, 6), (4, 0)]);
    println!("accepted resumes in {:.1} s", start.elapsed().as_secs_f64());
}

#[test]
fn force_starts_afresh_under_the_changed_configuration() {
    tch::set_num_threads(2);
    let start = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (cfg, out) = kbnet_run(dir.path());
    // One accepted resume first, so the run folder has a resumes.jsonl to lose.
    run_training(&cfg, &TrainOverrides { steps: Some(3), ..resume() }).unwrap();
    assert_eq!(read_log::<ResumeRecord>(&out.join(RESUME_LOG)).len(), 1);

    let mut changed = cfg.clone();
    changed.variant = Variant::PLMR;
    changed.loss.weights.w_s = 2.0;
    assert!(matches!(run_training(&changed, &resume()), Err(TrainError::ResumeConfigChanged { .. })));
    let report = run_training(&changed, &TrainOverrides { force: true, ..Default::default() }).unwrap();
    assert_eq!((report.start_step, report.final_step, report.resumed.as_ref()), (0, 2, None));
    let log: Vec<TrainRecord> = read_log(&out.join(TRAIN_LOG));
    assert_eq!(log.iter().map(|r| r.step).collect::<Vec<_>>(), [1, 2], "the old run's steps are gone");
    assert!(!out.join(RESUME_LOG).exists(), "a fresh run keeps the old run's resumes");
    assert_eq!(structmdc_train::list_checkpoints(&out).unwrap().into_iter().map(|c| c.0).collect::<Vec<_>>(), [2]);
    let state = read_state(&latest_checkpoint(&out).unwrap().unwrap()).unwrap();
    assert_eq!((state.config.variant, state.config.loss.weights.w_s), (Variant::PLMR, 2.0));
    assert_eq!(config_copy(&out), changed);
    // And the fresh run resumes under its own configuration.
    run_training(&changed, &TrainOverrides { steps: Some(3), ..resume() }).unwrap();
    println!("force in {:.1} s", start.elapsed().as_secs_f64());
}
