//! Save, load, identical output; strict name and shape checks.

mod common;

use structmdc_models::{
    load_checkpoint, load_checkpoint_with_config, save_checkpoint, DepthCompletionModel, ModelConfig, ModelError, Variant, CONFIG_FILE,
};
use tch::nn::VarStore;
use tch::Device;

#[test]
fn save_load_gives_identical_output() {
    common::init();
    let dir = tempfile::tempdir().unwrap();
    for variant in [Variant::P, Variant::PLMR] {
        let cfg = ModelConfig::tiny(variant);
        let vs = VarStore::new(Device::Cpu);
        let model = DepthCompletionModel::new(&vs.root(), &cfg);
        let (image, depth, validity, k) = common::inputs(variant, 1, 40, 56, 9);
        let before = tch::no_grad(|| model.forward(&image, &depth, &validity, &k));

        let path = dir.path().join(variant.name().replace('+', ""));
        let files = save_checkpoint(&path.join("epoch_3.safetensors"), &vs, &cfg).unwrap();
        assert_eq!(files.config, path.join(CONFIG_FILE));
        assert!(files.weights.is_file() && files.config.is_file());
        // No temporary files are left behind.
        assert_eq!(std::fs::read_dir(&path).unwrap().count(), 2);

        let (vs2, cfg2, model2) = load_checkpoint(&files.weights, Device::Cpu).unwrap();
        assert_eq!(cfg2, cfg);
        assert_eq!(vs2.variables().len(), vs.variables().len());
        let after = tch::no_grad(|| model2.forward(&image, &depth, &validity, &k));
        assert_eq!(common::max_abs_diff(&before, &after), 0.0, "{variant}");

        // A freshly initialised network differs (the test can fail).
        let vs3 = VarStore::new(Device::Cpu);
        let fresh = DepthCompletionModel::new(&vs3.root(), &cfg);
        let other = tch::no_grad(|| fresh.forward(&image, &depth, &validity, &k));
        assert!(common::max_abs_diff(&before, &other) > 0.0);
    }
}

#[test]
fn folder_path_writes_model_safetensors() {
    common::init();
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModelConfig::tiny(Variant::PLM);
    let vs = VarStore::new(Device::Cpu);
    let _m = DepthCompletionModel::new(&vs.root(), &cfg);
    let files = save_checkpoint(dir.path(), &vs, &cfg).unwrap();
    assert_eq!(files.weights, dir.path().join("model.safetensors"));
    let (_, cfg2, _) = load_checkpoint(dir.path(), Device::Cpu).unwrap();
    assert_eq!(cfg2.variant, Variant::PLM);
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&files.config).unwrap()).unwrap();
    assert_eq!(json["variant"], "P+L+M");
    // Not a safetensors name.
    assert!(matches!(save_checkpoint(&dir.path().join("w.ot"), &vs, &cfg), Err(ModelError::NotSafetensors { .. })));
}

#[test]
fn loading_kbnet_into_struct_mdc_fails_clearly() {
    common::init();
    let dir = tempfile::tempdir().unwrap();
    let cfg_p = ModelConfig::for_variant(Variant::P);
    let vs = VarStore::new(Device::Cpu);
    let _m = DepthCompletionModel::new(&vs.root(), &cfg_p);
    let files = save_checkpoint(&dir.path().join("kbnet.safetensors"), &vs, &cfg_p).unwrap();

    let cfg_s = ModelConfig::for_variant(Variant::PLMR);
    let err = load_checkpoint_with_config(&files.weights, &cfg_s, Device::Cpu).unwrap_err();
    let msg = err.to_string();
    match &err {
        ModelError::CheckpointMismatch { variant, mismatch, .. } => {
            assert_eq!(variant, "P+L+M+R");
            assert_eq!(mismatch.missing.len(), 11, "{:?}", mismatch.missing); // the 11 MDR convolutions
            assert!(mismatch.missing.iter().all(|n| n.starts_with("mdr.")));
            assert_eq!(mismatch.unexpected.len(), 4, "{:?}", mismatch.unexpected); // 3 pool convs + fuse conv
            assert!(mismatch.unexpected.iter().all(|n| n.starts_with("front_end.")));
            assert!(mismatch.mis_shaped.is_empty());
        }
        other => panic!("expected a mismatch, got {other}"),
    }
    assert!(msg.contains("kbnet.safetensors") && msg.contains("missing") && msg.contains("mdr.conv_image.weight"), "{msg}");
    assert!(msg.contains("unexpected") && msg.contains("front_end.conv.weight"), "{msg}");
}

#[test]
fn mis_shaped_variables_are_listed_and_nothing_loads() {
    common::init();
    let dir = tempfile::tempdir().unwrap();
    let cfg_a = ModelConfig::tiny(Variant::P);
    let vs = VarStore::new(Device::Cpu);
    let _m = DepthCompletionModel::new(&vs.root(), &cfg_a);
    let files = save_checkpoint(&dir.path().join("a.safetensors"), &vs, &cfg_a).unwrap();

    // Same names, different depth filters at level 2.
    let mut cfg_b = cfg_a.clone();
    cfg_b.encoder_depth_filters[2] += 4;
    let err = load_checkpoint_with_config(&files.weights, &cfg_b, Device::Cpu).unwrap_err();
    match err {
        ModelError::CheckpointMismatch { mismatch, .. } => {
            assert!(mismatch.missing.is_empty() && mismatch.unexpected.is_empty());
            let names: Vec<&str> = mismatch.mis_shaped.iter().map(|m| m.name.as_str()).collect();
            // Level 2 produces the depth features; level 3 and the decoder read them.
            assert!(names.contains(&"encoder.level2.conv_depth.weight"), "{names:?}");
            assert!(names.contains(&"encoder.level3.conv_depth.weight"), "{names:?}");
            let m = mismatch.mis_shaped.iter().find(|m| m.name == "encoder.level2.conv_depth.weight").unwrap();
            assert_eq!(m.expected[0], m.found[0] + 4);
        }
        other => panic!("expected a mismatch, got {other}"),
    }

    // Missing files are typed errors naming the file.
    let missing = dir.path().join("empty").join("nothing.safetensors");
    let e = load_checkpoint_with_config(&missing, &cfg_a, Device::Cpu).unwrap_err().to_string();
    assert!(e.contains("nothing.safetensors"), "{e}");
    let e = load_checkpoint(&missing, Device::Cpu).unwrap_err().to_string();
    assert!(e.contains(CONFIG_FILE), "{e}");
}

#[test]
fn nan_and_wrong_dtype_weights_are_refused() {
    common::init();
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModelConfig::tiny(Variant::P);
    let vs = VarStore::new(Device::Cpu);
    let _m = DepthCompletionModel::new(&vs.root(), &cfg);
    let files = save_checkpoint(dir.path(), &vs, &cfg).unwrap();
    let named: Vec<(String, tch::Tensor)> = tch::Tensor::read_safetensors(&files.weights).unwrap();
    let write_with = |change: &dyn Fn(&tch::Tensor) -> tch::Tensor| {
        let mut v: Vec<(String, tch::Tensor)> = named.iter().map(|(n, t)| (n.clone(), t.shallow_clone())).collect();
        v[0].1 = change(&v[0].1);
        tch::Tensor::write_safetensors(&v, &files.weights).unwrap();
        load_checkpoint(dir.path(), Device::Cpu).err().map(|e| e.to_string())
    };
    let nan = write_with(&|t| {
        let c = t.copy();
        let _ = c.flatten(0, -1).narrow(0, 0, 1).fill_(f64::NAN);
        c
    });
    assert!(nan.as_deref().is_some_and(|e| e.contains("NaN or infinite")), "{nan:?}");
    let inf = write_with(&|t| t.copy().fill_(f64::INFINITY));
    assert!(inf.as_deref().is_some_and(|e| e.contains("NaN or infinite")), "{inf:?}");
    let f64_weights = write_with(&|t| t.to_kind(tch::Kind::Double));
    assert!(f64_weights.as_deref().is_some_and(|e| e.contains("dtype Double")), "{f64_weights:?}");
    // Unchanged weights load.
    assert_eq!(write_with(&|t| t.shallow_clone()), None);
}
