//! A training checkpoint gives back the input spec its run used: `InputSpec::for_checkpoint` (the
//! infer crate, which reads `state.json` without the training crate) and `TrainConfig::input_spec`
//! agree on every setting, so evaluation and `complete` feed a network what its training fed it.

use structmdc_features::FeatureBudget;
use structmdc_infer::{InputSpec, TRAINING_STATE_FILE};
use structmdc_models::Variant;
use structmdc_raster::FillMode;
use structmdc_train::TrainConfig;

#[test]
fn a_checkpoints_state_gives_back_the_runs_input_spec() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synth-tiny.json");
    let mut cfg = TrainConfig::from_file(&root).unwrap();
    // Every setting away from its default, so a field the reader missed shows.
    cfg.variant = Variant::PLM;
    cfg.mesh.merge_distance = 0.75;
    cfg.mesh.occlusion_tolerance = 0.33;
    cfg.fill_mode = if cfg.fill_mode == FillMode::Plane { FillMode::ImageLinear } else { FillMode::Plane };
    cfg.budget = FeatureBudget::unconstrained();
    cfg.loss.outlier_kernel_size = 5;
    cfg.loss.outlier_threshold_m = 0.9;
    let dir = tempfile::tempdir().unwrap();
    let state = serde_json::json!({ "step": 7, "config": cfg });
    std::fs::write(dir.path().join(TRAINING_STATE_FILE), state.to_string()).unwrap();

    let (spec, step) = InputSpec::for_checkpoint(dir.path(), Variant::PLM).unwrap();
    assert_eq!(step, Some(7));
    assert_eq!(spec, cfg.input_spec());
    assert_ne!(spec, InputSpec::for_variant(Variant::PLM), "the test must move every setting off its default");

    // No state file (an import): the variant's defaults, no step.
    let empty = tempfile::tempdir().unwrap();
    assert_eq!(InputSpec::for_checkpoint(empty.path(), Variant::P).unwrap(), (InputSpec::for_variant(Variant::P), None));
    // A damaged state file is an error naming it, not silently the defaults.
    std::fs::write(empty.path().join(TRAINING_STATE_FILE), "{ not json").unwrap();
    let e = InputSpec::for_checkpoint(empty.path(), Variant::P).unwrap_err().to_string();
    assert!(e.contains(TRAINING_STATE_FILE), "{e}");
}
