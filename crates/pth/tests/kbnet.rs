//! The KBNet checkpoint the authors' own `save_model` wrote with PyTorch 2.11, in both of torch's formats
//! (copied from the project's parity fixtures; see tests/fixtures/make_fixtures.py for the others).

mod common;

use common::fixture;
use structmdc_pth::{load, tensors, DType, Format, Value};

const STATE_DICTS: [(&str, usize); 3] =
    [("sparse_to_dense_pool_state_dict", 4), ("encoder_state_dict", 20), ("decoder_state_dict", 11)];

fn both() -> (Value, Value) {
    (load(&fixture("kbnet_depth_model.pth")).unwrap(), load(&fixture("kbnet_depth_model-legacy.pth")).unwrap())
}

#[test]
fn formats_are_detected() {
    assert_eq!(Format::detect(&common::fixture_bytes("kbnet_depth_model.pth")), Some(Format::Zip));
    assert_eq!(Format::detect(&common::fixture_bytes("kbnet_depth_model-legacy.pth")), Some(Format::Legacy));
}

#[test]
fn both_formats_hold_the_same_top_level_keys_and_train_step() {
    let (zip, legacy) = both();
    for value in [zip, legacy] {
        let keys: Vec<&str> = value.as_dict().unwrap().iter().map(|(k, _)| k.as_str().unwrap()).collect();
        assert_eq!(
            keys,
            [
                "train_step",
                "optimizer_state_dict",
                "sparse_to_dense_pool_state_dict",
                "encoder_state_dict",
                "decoder_state_dict"
            ]
        );
        // torch.load reads train_step 1 from both files.
        assert_eq!(value.get("train_step").and_then(Value::as_int), Some(1));
    }
}

#[test]
fn state_dicts_are_non_empty_float_tensors_named_with_the_dataparallel_prefix() {
    let (zip, legacy) = both();
    for value in [zip, legacy] {
        for (key, count) in STATE_DICTS {
            let dict = value.get(key).and_then(Value::as_state_dict).unwrap_or_else(|| panic!("{key}"));
            assert_eq!(dict.len(), count, "{key}");
            for (name, t) in dict {
                assert!(name.starts_with("module."), "{key}: {name}");
                assert_eq!(t.dtype(), DType::Float32, "{name}");
                assert!(t.numel() > 0, "{name}");
                assert_eq!(t.data().len(), t.numel() * 4);
                assert!(t.to_f32_vec().iter().all(|v| v.is_finite()), "{name}");
            }
        }
        // The parameter count the fixtures' README gives for this KBNet.
        let parameters: usize = STATE_DICTS
            .iter()
            .flat_map(|(key, _)| value.get(key).unwrap().as_state_dict().unwrap())
            .map(|(_, t)| t.numel())
            .sum();
        assert_eq!(parameters, 28_976);
        let pool = value.get("sparse_to_dense_pool_state_dict").unwrap();
        assert_eq!(pool.get("module.pool_convs.0.conv.weight").unwrap().as_tensor().unwrap().shape(), [8, 5, 1, 1]);
        let enc = value.get("encoder_state_dict").unwrap();
        let w = enc.get("module.conv0_image.conv.weight").unwrap().as_tensor().unwrap();
        // The first values torch.load reads.
        assert_eq!(w.to_f64_vec()[..3], [0.01230096910148859, 0.05934639647603035, 0.04750731214880943]);
    }
}

#[test]
fn tensor_sums_equal_torch_bit_for_bit() {
    // Sums of every element as f64, in order, computed from torch.load's tensors in Python.
    let expected = [
        ("sparse_to_dense_pool_state_dict", -14.158609263889957),
        ("encoder_state_dict", 5.002091133108479),
        ("decoder_state_dict", 4.948852547711795),
    ];
    let (zip, legacy) = both();
    for value in [zip, legacy] {
        for (key, sum) in expected {
            let mut s = 0.0f64;
            for (_, t) in value.get(key).unwrap().as_state_dict().unwrap() {
                for v in t.to_f64_vec() {
                    s += v;
                }
            }
            assert_eq!(s, sum, "{key}");
        }
    }
}

#[test]
fn names_shapes_and_bits_agree_across_formats() {
    let (zip, legacy) = both();
    let a = tensors(&zip);
    let b = tensors(&legacy);
    assert_eq!(a.len(), 137, "35 parameters + 34 x (step, exp_avg, exp_avg_sq)");
    assert_eq!(a.len(), b.len());
    for ((na, ta), (nb, tb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert_eq!(ta.shape(), tb.shape(), "{na}");
        assert_eq!(ta.data(), tb.data(), "{na}");
    }
    // Everything else (hyper-parameters, ints, lists) agrees too.
    assert_eq!(zip, legacy);
}

#[test]
fn optimizer_state_is_an_adam_state() {
    let (zip, legacy) = both();
    for value in [zip, legacy] {
        let opt = value.get("optimizer_state_dict").unwrap();
        let state = opt.get("state").unwrap().as_dict().unwrap();
        // 35 parameters; number 18 never had a gradient, so Adam holds no state for it (as torch.load shows).
        let ids: Vec<i64> = state.iter().map(|(k, _)| k.as_int().unwrap()).collect();
        assert_eq!(ids, (0..35).filter(|&i| i != 18).collect::<Vec<i64>>());
        for (_, entry) in state {
            let step = entry.get("step").unwrap().as_tensor().unwrap();
            assert!(step.shape().is_empty(), "a 0-d step tensor");
            assert_eq!(step.to_f32_vec(), [60.0], "60 Adam steps were taken");
            let avg = entry.get("exp_avg").unwrap().as_tensor().unwrap();
            let avg_sq = entry.get("exp_avg_sq").unwrap().as_tensor().unwrap();
            assert_eq!(avg.shape(), avg_sq.shape());
            assert!(avg_sq.to_f32_vec().iter().all(|&v| v >= 0.0));
        }
        let groups = opt.get("param_groups").unwrap().as_list().unwrap();
        assert_eq!(groups.len(), 1);
        let g = &groups[0];
        assert_eq!(g.get("lr").and_then(Value::as_float), Some(0.001));
        let betas = g.get("betas").unwrap();
        assert_eq!(betas, &Value::Tuple(vec![Value::Float(0.9), Value::Float(0.999)]));
        assert_eq!(g.get("amsgrad"), Some(&Value::Bool(false)));
        assert_eq!(g.get("foreach"), Some(&Value::None));
        let params: Vec<i64> =
            g.get("params").unwrap().as_list().unwrap().iter().map(|v| v.as_int().unwrap()).collect();
        assert_eq!(params, (0..35).collect::<Vec<i64>>());
    }
}

#[test]
fn load_wraps_errors_with_the_path() {
    let missing = fixture("no-such-file.pth");
    let err = load(&missing).unwrap_err();
    assert!(matches!(err, structmdc_pth::PthError::Io { .. }));
    assert!(err.to_string().contains("no-such-file.pth"));

    let dir = std::env::temp_dir().join(format!("structmdc-pth-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("cut.pth");
    let bytes = common::fixture_bytes("kbnet_depth_model-legacy.pth");
    std::fs::write(&path, &bytes[..5000]).unwrap();
    let err = load(&path).unwrap_err();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(matches!(err, structmdc_pth::PthError::InFile { .. }));
    assert!(err.to_string().contains("cut.pth"), "{err}");
    assert!(matches!(err.inner(), structmdc_pth::PthError::Truncated { .. }), "{err}");
}
