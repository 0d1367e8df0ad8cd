//! A training step reads the device back to the host once. On a GPU every read waits for all the
//! work queued before it, so a loop that reads many scalars a step leaves the GPU idle between
//! them. libtorch has no hook for device-to-host copies: every read of the step goes through
//! `structmdc_models::host::read`, which counts it, and this test holds the step to the count.
//!
//! One read a step is the floor while `train_log.jsonl` has a record a step: the record's values
//! (loss, terms, counts) are read together, after the backward pass. Before (issue 26), the
//! unsupervised step read 11 scalars one by one (12 for the pool variants, whose input validity
//! went through `remove_outliers` too): the loss before backward, five terms, two counts and two
//! valid fractions in `total_loss`, and `remove_outliers`' data maximum.
//!
//! One test in this binary: the counter is process-wide, and another test's reads on a parallel
//! thread would land in it.

mod common;

use std::time::Instant;

use structmdc_models::{host, Variant};
use structmdc_train::loader::build_batch;
use structmdc_train::{Supervision, Trainer};

const STEPS: u64 = 3;

#[test]
fn a_training_step_reads_the_device_once() {
    tch::set_num_threads(2);
    let dir = tempfile::tempdir().unwrap();
    let data = common::prepared(dir.path(), 1, 6, 96, 64);
    let base = common::tiny_config(&data, &dir.path().join("run"), STEPS, [48, 64]);
    let pool = structmdc_train::TrainConfig { variant: Variant::P, ..base.clone() };
    let pose_on_mesh = structmdc_train::TrainConfig { supervision: Supervision::PoseOnMesh, ..base.clone() };
    let ground_truth = structmdc_train::TrainConfig { supervision: Supervision::GroundTruth, ..base.clone() };
    for (name, cfg) in
        [("P+L+M+R", &base), ("P (outlier-filtered input)", &pool), ("pose-on-mesh", &pose_on_mesh), ("ground truth", &ground_truth)]
    {
        let mut trainer = Trainer::new(cfg).unwrap();
        let spec = trainer.loader_spec();
        for i in 0..STEPS {
            let batch = build_batch(&spec, i).unwrap();
            let before = host::reads();
            let record = trainer.train_step(&batch, Instant::now()).unwrap();
            let reads = host::reads() - before;
            assert_eq!(reads, 1, "{name}: step {} read the device {reads} times", i + 1);
            // The one read carries the whole record.
            assert!(record.loss.is_finite() && record.loss > 0.0, "{name}: {record:?}");
            assert!(record.valid_fraction > 0.0 && record.valid_fraction <= 1.0, "{name}: {record:?}");
        }
        eprintln!("{name}: {STEPS} steps, 1 host read each");
    }
}
