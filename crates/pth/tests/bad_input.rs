//! Damaged and hostile checkpoints: each must be a specific [`PthError`], never a panic, and never an
//! allocation of what the file merely claims.

mod common;

use common::{f32_bytes, fixture, fixture_bytes, legacy_checkpoint, tensor_dict, zip_checkpoint, zip_file, Pickler};
use structmdc_pth::{load, load_bytes, load_bytes_with, Limits, PthError, Value};

/// `{"t": tensor}` on a float storage "0" of `numel` elements holding `data`, in both formats.
fn crafted(numel: i64, data: &[u8], offset: i64, size: &[i64], stride: &[i64]) -> [Vec<u8>; 2] {
    let zip = zip_checkpoint(&tensor_dict(numel, false, offset, size, stride), &[("0", data)]);
    let legacy_numel = (data.len() / 4) as i64;
    let legacy = legacy_checkpoint(&tensor_dict(numel, true, offset, size, stride), &[("0", legacy_numel, data)]);
    [zip, legacy]
}

fn both_fail(files: [Vec<u8>; 2], check: impl Fn(&PthError) -> bool) {
    for (format, bytes) in ["zip", "legacy"].iter().zip(files) {
        let err = load_bytes(&bytes).expect_err(format);
        assert!(check(&err), "{format}: unexpected error {err:?}");
    }
}

#[test]
fn crafted_checkpoints_are_valid_before_they_are_broken() {
    // The writer the broken cases use makes files that load: a 2x2 block at offset 1, stride (3, 1), of 0..8.
    for bytes in crafted(8, &f32_bytes(8), 1, &[2, 2], &[3, 1]) {
        let v = load_bytes(&bytes).unwrap();
        let t = v.get("t").unwrap().as_tensor().unwrap();
        assert_eq!(t.shape(), [2, 2]);
        assert_eq!(t.to_f32_vec(), [1.0, 2.0, 4.0, 5.0]);
    }
}

/// A legacy checkpoint whose tensor lies on a view `(view key, offset, size)` of an 8-element root storage.
fn legacy_view(view_offset: i64, view_size: i64, offset: i64, size: i64) -> Vec<u8> {
    let mut p = Pickler::new();
    p.op(b'}').str("t").global("torch._utils", "_rebuild_tensor_v2").mark();
    p.mark().str("storage").global("torch", "FloatStorage").str("root").str("cpu").int(8);
    p.mark().str("view").int(view_offset).int(view_size).tuple();
    p.tuple().op(b'Q').int(offset).ints_tuple(&[size]).ints_tuple(&[1]).op(0x89);
    p.global("collections", "OrderedDict").op(b')').op(b'R').tuple().op(b'R').op(b's');
    legacy_checkpoint(&p.stop(), &[("root", 8, &f32_bytes(8))])
}

#[test]
fn legacy_storage_views_are_honoured_and_checked() {
    // Elements 1..3 of the view that starts at element 2 of the root: root elements 3, 4.
    let v = load_bytes(&legacy_view(2, 4, 1, 2)).unwrap();
    assert_eq!(v.get("t").unwrap().as_tensor().unwrap().to_f32_vec(), [3.0, 4.0]);
    // The tensor is bounded by the view, not by the root.
    let err = load_bytes(&legacy_view(2, 4, 3, 2)).unwrap_err();
    assert!(matches!(err, PthError::OutOfBounds { needed_elements: 5, storage_elements: 4, .. }), "{err:?}");
    // The view is bounded by the root.
    let err = load_bytes(&legacy_view(6, 4, 0, 1)).unwrap_err();
    assert!(matches!(err, PthError::OutOfBounds { needed_elements: 10, storage_elements: 8, .. }), "{err:?}");
    assert!(matches!(load_bytes(&legacy_view(-1, 4, 0, 1)), Err(PthError::NegativeOffset { value: -1, .. })));
}

#[test]
fn truncated_legacy_files_are_truncated_errors() {
    let bytes = fixture_bytes("kbnet_depth_model-legacy.pth");
    // In the magic number, the system info, the object pickle (137..24346), the key list (..27231), a storage
    // header, storages.
    for cut in [1, 12, 100, 5000, 24400, 27235, 100_000, bytes.len() - 1] {
        let err = load_bytes(&bytes[..cut]).unwrap_err();
        assert!(matches!(err, PthError::Truncated { .. }), "cut at {cut}: {err:?}");
    }
    assert!(matches!(load_bytes(&[]), Err(PthError::UnknownFormat)));
}

#[test]
fn truncated_zip_files_are_zip_errors() {
    let bytes = fixture_bytes("kbnet_depth_model.pth");
    for cut in [2, 3] {
        assert!(matches!(load_bytes(&bytes[..cut]), Err(PthError::UnknownFormat)), "cut at {cut}");
    }
    // In the first local header, in data.pkl, in a storage, in the central directory, in the end record.
    for cut in [30, 20_000, 200_000, bytes.len() - 2000, bytes.len() - 1] {
        let err = load_bytes(&bytes[..cut]).unwrap_err();
        assert!(matches!(err, PthError::Zip { .. }), "cut at {cut}: {err:?}");
    }
}

#[test]
fn a_truncated_data_pkl_inside_a_valid_zip_is_a_truncated_error() {
    let pkl = tensor_dict(8, false, 0, &[8], &[1]);
    for cut in [1, 2, 10, pkl.len() / 2, pkl.len() - 1] {
        let bytes = zip_checkpoint(&pkl[..cut], &[("0", &f32_bytes(8))]);
        let err = load_bytes(&bytes).unwrap_err();
        assert!(matches!(err, PthError::Truncated { .. }), "cut at {cut}: {err:?}");
    }
}

#[test]
fn a_zip_without_data_pkl_is_refused() {
    let bytes = zip_file(&[("archive/version", b"3\n"), ("archive/data/0", &f32_bytes(4))], false);
    assert!(matches!(load_bytes(&bytes), Err(PthError::MissingDataPkl)));
    let two = zip_file(&[("a/data.pkl", b"\x80\x02N."), ("b/data.pkl", b"\x80\x02N.")], false);
    assert!(matches!(load_bytes(&two), Err(PthError::MultipleDataPkl { .. })));
}

#[test]
fn a_zip_storage_entry_that_is_missing_is_named() {
    let bytes = zip_checkpoint(&tensor_dict(4, false, 0, &[4], &[1]), &[("1", &f32_bytes(4))]);
    match load_bytes(&bytes) {
        Err(PthError::MissingStorage { key }) => assert_eq!(key, "0"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn os_system_from_real_torch_save_is_refused_and_named() {
    // torch.save of an object whose __reduce__ is (os.system, ...): pickle spells it `posix.system`.
    let err = load(&fixture("evil-os-system.pth")).unwrap_err();
    match err.inner() {
        PthError::DisallowedGlobal { module, name, .. } => {
            assert_eq!((module.as_str(), name.as_str()), ("posix", "system"))
        }
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("`posix.system`"), "{err}");
    // Protocol 2 spells builtins.eval `__builtin__.eval`.
    let err = load(&fixture("evil-eval-legacy.pth")).unwrap_err();
    assert!(err.to_string().contains("`__builtin__.eval`"), "{err}");
}

#[test]
fn every_global_outside_the_allow_list_is_refused() {
    for (module, name) in [
        ("os", "system"),
        ("builtins", "eval"),
        ("__builtin__", "getattr"),
        ("torch", "load"),
        ("torch._utils", "_rebuild_qtensor"),
    ] {
        // Through GLOBAL ...
        let pkl = Pickler::new().global(module, name).op(b')').op(b'R').stop();
        let err = load_bytes(&zip_checkpoint(&pkl, &[])).unwrap_err();
        assert!(err.to_string().contains(&format!("`{module}.{name}`")), "{err}");
        assert!(matches!(err, PthError::DisallowedGlobal { .. }));
        // ... and through protocol 4's STACK_GLOBAL.
        let mut p = Pickler(vec![0x80, 4]);
        p.op(0x8c).raw(&[module.len() as u8]).raw(module.as_bytes());
        p.op(0x8c).raw(&[name.len() as u8]).raw(name.as_bytes()).op(0x93);
        let err = load_bytes(&zip_checkpoint(&p.stop(), &[])).unwrap_err();
        assert!(
            matches!(&err, PthError::DisallowedGlobal { module: m, name: n, .. } if m == module && n == name),
            "{err:?}"
        );
    }
}

#[test]
fn a_storage_shorter_than_its_reference_is_refused() {
    // The reference claims 8 elements; the file holds 4.
    let [zip, legacy] = crafted(8, &f32_bytes(4), 0, &[8], &[1]);
    for bytes in [zip, legacy] {
        match load_bytes(&bytes) {
            Err(PthError::StorageTooShort { key, needed, available }) => {
                assert_eq!((key.as_str(), needed, available), ("0", 32, 16));
            }
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn negative_sizes_strides_and_offsets_are_refused() {
    both_fail(crafted(4, &f32_bytes(4), 3, &[2], &[-1]), |e| matches!(e, PthError::NegativeStride { value: -1, .. }));
    both_fail(crafted(4, &f32_bytes(4), 0, &[-2], &[1]), |e| matches!(e, PthError::NegativeSize { value: -2, .. }));
    both_fail(crafted(4, &f32_bytes(4), -1, &[2], &[1]), |e| matches!(e, PthError::NegativeOffset { value: -1, .. }));
    both_fail(crafted(-4, &f32_bytes(4), 0, &[2], &[1]), |e| matches!(e, PthError::NegativeSize { value: -4, .. }));
}

#[test]
fn tensors_reaching_past_their_storage_are_refused() {
    let out_of_bounds = |e: &PthError| matches!(e, PthError::OutOfBounds { storage_elements: 4, .. });
    // Offset past the end.
    both_fail(crafted(4, &f32_bytes(4), 5, &[1], &[1]), out_of_bounds);
    // Offset plus extent one past the end.
    both_fail(crafted(4, &f32_bytes(4), 1, &[4], &[1]), out_of_bounds);
    // Strides that step past the end.
    both_fail(crafted(4, &f32_bytes(4), 0, &[2, 2], &[3, 1]), out_of_bounds);
    // More sizes than strides.
    both_fail(crafted(4, &f32_bytes(4), 0, &[2, 2], &[1]), |e| matches!(e, PthError::Malformed { .. }));
}

#[test]
fn absurd_element_counts_do_not_allocate() {
    // A storage of 2^60 floats in a 16-byte entry.
    let [zip, _] = crafted(1 << 60, &f32_bytes(4), 0, &[4], &[1]);
    assert!(matches!(load_bytes(&zip), Err(PthError::StorageTooShort { needed, .. }) if needed == 1 << 62));
    // Its byte count overflows.
    both_fail(crafted(1 << 62, &f32_bytes(4), 0, &[4], &[1]), |e| matches!(e, PthError::NumelOverflow { .. }));
    // A shape whose element count overflows.
    both_fail(crafted(4, &f32_bytes(4), 0, &[1 << 40, 1 << 40], &[0, 0]), |e| {
        matches!(e, PthError::NumelOverflow { .. })
    });
    // 2^60 elements that a stride of 0 keeps in bounds: the output budget refuses them before allocating.
    both_fail(crafted(4, &f32_bytes(4), 0, &[1 << 30, 1 << 30], &[0, 0]), |e| matches!(e, PthError::TooLarge { .. }));
    // A legacy storage header claiming 2^60 elements.
    let legacy = legacy_checkpoint(&tensor_dict(4, true, 0, &[4], &[1]), &[("0", 1 << 60, &f32_bytes(4))]);
    assert!(matches!(load_bytes(&legacy), Err(PthError::Truncated { .. })));
    // A string claiming 4 GiB.
    let pkl = [&b"\x80\x02X\xff\xff\xff\xff"[..], b"abc"].concat();
    assert!(matches!(load_bytes(&zip_checkpoint(&pkl, &[])), Err(PthError::Truncated { .. })));
    let pkl = [&b"\x80\x04\x8d"[..], &u64::MAX.to_le_bytes(), b"abc"].concat();
    assert!(matches!(load_bytes(&zip_checkpoint(&pkl, &[])), Err(PthError::Truncated { .. })));
}

#[test]
fn the_output_budget_can_be_set() {
    // 4096 bytes of tensor data (and a 1-byte key): refused under 4000 bytes, read under 8192.
    let [zip, legacy] = crafted(1024, &f32_bytes(1024), 0, &[1024], &[1]);
    let tight = Limits { max_output_bytes: Some(4000), ..Limits::default() };
    let enough = Limits { max_output_bytes: Some(8192), ..Limits::default() };
    for bytes in [&zip, &legacy] {
        assert!(matches!(load_bytes_with(bytes, &tight), Err(PthError::TooLarge { limit: 4000, .. })));
        assert_eq!(load_bytes_with(bytes, &enough).unwrap().get("t").unwrap().as_tensor().unwrap().numel(), 1024);
    }
    let shallow = Limits { max_depth: 2, ..Limits::default() };
    assert!(matches!(load_bytes_with(&fixture_bytes("misc.pth"), &shallow), Err(PthError::TooDeep { limit: 2 })));
}

/// Loads a bare pickle as the object of a zip checkpoint with no storages.
fn object(pkl: &[u8]) -> Result<Value, PthError> {
    load_bytes(&zip_checkpoint(pkl, &[]))
}

#[test]
fn memo_stack_and_mark_errors_are_typed() {
    assert!(matches!(object(b"\x80\x02h\x05."), Err(PthError::MissingMemo { index: 5, .. })));
    assert!(matches!(object(b"\x80\x02j\x00\x00\x00\x01."), Err(PthError::MissingMemo { index: 16_777_216, .. })));
    assert!(matches!(object(b"\x80\x02."), Err(PthError::StackUnderflow { .. })));
    assert!(matches!(object(b"\x80\x02Na."), Err(PthError::StackUnderflow { .. })));
    assert!(
        matches!(object(b"\x80\x02](a."), Err(PthError::StackUnderflow { .. })),
        "APPEND cannot reach below a MARK"
    );
    assert!(matches!(object(b"\x80\x02Nt."), Err(PthError::MissingMark { .. })));
    assert!(matches!(object(b"\x80\x02\x85."), Err(PthError::StackUnderflow { .. })));
    assert!(matches!(object(b"\x80\x02q\x00."), Err(PthError::StackUnderflow { .. })));
    assert!(matches!(object(b"\x80\x02Ja."), Err(PthError::Truncated { .. })));
    assert!(matches!(object(b"\x80\x02\xff."), Err(PthError::UnsupportedOpcode { opcode: 0xff, .. })));
    assert!(matches!(object(b"\x80\x02NNNs."), Err(PthError::Malformed { .. })), "SETITEM on a non-dict");
    assert!(matches!(object(b"\x80\x02X\x02\x00\x00\x00\xff\xfe."), Err(PthError::InvalidUtf8 { .. })));
    let big = [&b"\x80\x02\x8a\x0a"[..], &[1; 10], b"."].concat();
    assert!(matches!(object(&big), Err(PthError::IntTooLarge { .. })));
    // A persistent id that is not a storage tuple.
    assert!(matches!(object(b"\x80\x02NQ."), Err(PthError::Malformed { .. })));
    assert!(matches!(object(b"\x80\x02)Q."), Err(PthError::BadStorageRef { .. })));
    // An allowed global called wrongly.
    let mut p = Pickler::new();
    p.global("torch._utils", "_rebuild_tensor_v2").mark().int(1).tuple().op(b'R');
    assert!(matches!(object(&p.stop()), Err(PthError::Malformed { .. })));
}

#[test]
fn negative_ints_and_wide_longs_read_correctly() {
    let mut p = Pickler::new();
    p.op(b']').mark().int(-5).int(i64::MIN).int(i64::MAX);
    // LONG1 of 9 bytes that still fits: -1 sign-extended.
    p.op(0x8a).raw(&[9]).raw(&[0xff; 9]);
    // Protocol 0's INT and LONG text forms.
    p.raw(b"I01\nI-17\nL123L\n").op(b'e');
    let v = object(&p.stop()).unwrap();
    let expected = [
        Value::Int(-5),
        Value::Int(i64::MIN),
        Value::Int(i64::MAX),
        Value::Int(-1),
        Value::Bool(true),
        Value::Int(-17),
        Value::Int(123),
    ];
    assert_eq!(v, Value::List(expected.to_vec()));
}

#[test]
fn re_setting_a_dict_key_keeps_its_place() {
    let mut p = Pickler::new();
    p.op(b'}').mark().str("a").int(1).str("b").int(2).str("a").int(3).op(b'u');
    let v = object(&p.stop()).unwrap();
    assert_eq!(v, Value::Dict(vec![(Value::Str("a".into()), Value::Int(3)), (Value::Str("b".into()), Value::Int(2))]));
}

#[test]
fn deep_nesting_and_cycles_are_bounded() {
    // 100 000 nested lists: no stack overflow while reading, converting or dropping.
    let mut deep = vec![0x80, 2];
    deep.extend(std::iter::repeat_n(b']', 100_000));
    deep.extend(std::iter::repeat_n(b'a', 99_999));
    deep.push(b'.');
    assert!(matches!(object(&deep), Err(PthError::TooDeep { limit: 128 })));
    // Within the limit it loads.
    let mut ok = vec![0x80, 2];
    ok.extend(std::iter::repeat_n(b']', 100));
    ok.extend(std::iter::repeat_n(b'a', 99));
    ok.push(b'.');
    assert!(object(&ok).is_ok());
    // A list that contains itself.
    assert!(matches!(object(b"\x80\x02]q\x00h\x00a."), Err(PthError::TooDeep { .. })));
    // Lists built top-down through the memo, each appended to its parent while still empty.
    let mut p = Pickler::new();
    for i in 0..200u8 {
        p.op(b']').op(b'q').raw(&[i]).op(b'0');
    }
    for i in 0..199u8 {
        p.op(b'h').raw(&[i]).op(b'h').raw(&[i + 1]).op(b'a').op(b'0');
    }
    p.op(b'h').raw(&[0]);
    assert!(matches!(object(&p.stop()), Err(PthError::TooDeep { .. })));
}

#[test]
fn shared_containers_cannot_expand_exponentially() {
    // l0 = [], l(i+1) = [li, li]: 2^60 leaves from a few hundred bytes.
    let mut p = Pickler::new();
    p.op(b']').op(b'q').raw(&[0]).op(b'0');
    for i in 0..60u8 {
        p.op(b'h').raw(&[i]).op(b'h').raw(&[i]).op(0x86).op(b'q').raw(&[i + 1]).op(b'0');
    }
    p.op(b'h').raw(&[60]);
    assert!(matches!(object(&p.stop()), Err(PthError::TooLarge { .. })));
}

#[test]
fn calls_on_one_huge_memoised_list_cannot_grow_quadratically() {
    // OrderedDict(l) 2000 times on the same 10 000-pair list: 20 million dict entries from 34 kB, unless refused.
    let mut p = Pickler::new();
    p.global("collections", "OrderedDict").op(b'q').raw(&[0]).op(b'0');
    p.op(b'K').raw(&[1]).op(b'K').raw(&[2]).op(0x86).op(b'q').raw(&[1]).op(b'0');
    p.op(b']').mark();
    for _ in 0..10_000 {
        p.op(b'h').raw(&[1]);
    }
    p.op(b'e').op(b'q').raw(&[2]).op(b'0').op(b']');
    for _ in 0..2000 {
        p.op(b'h').raw(&[0]).op(b'h').raw(&[2]).op(0x85).op(b'R').op(b'a');
    }
    // Refused while reading the pickle, not later when the tree is built.
    let err = object(&p.stop()).unwrap_err();
    assert!(matches!(&err, PthError::TooLarge { what, .. } if what.contains("items copied")), "{err:?}");
    // A few calls are fine.
    let mut p = Pickler::new();
    p.global("collections", "OrderedDict").op(b'q').raw(&[0]).op(b'0');
    p.op(b'K').raw(&[1]).op(b'K').raw(&[2]).op(0x86).op(b'q').raw(&[1]).op(b'0');
    p.op(b']').mark().op(b'h').raw(&[1]).op(b'e').op(b'q').raw(&[2]).op(b'0').op(b']');
    for _ in 0..3 {
        p.op(b'h').raw(&[0]).op(b'h').raw(&[2]).op(0x85).op(b'R').op(b'a');
    }
    let one = Value::Dict(vec![(Value::Int(1), Value::Int(2))]);
    assert_eq!(object(&p.stop()).unwrap(), Value::List(vec![one.clone(), one.clone(), one]));
}

#[test]
fn a_big_endian_zip_is_refused() {
    let bytes = zip_file(
        &[
            ("archive/data.pkl", &tensor_dict(4, false, 0, &[4], &[1])),
            ("archive/byteorder", b"big"),
            ("archive/data/0", &f32_bytes(4)),
        ],
        false,
    );
    assert!(matches!(load_bytes(&bytes), Err(PthError::BigEndian { .. })));
    assert!(matches!(load_bytes(b"not a checkpoint"), Err(PthError::UnknownFormat)));
}

#[test]
fn a_legacy_file_with_a_wrong_magic_or_version_is_refused() {
    let good = fixture_bytes("views-legacy.pth");
    let mut bad_magic = good.clone();
    bad_magic[4] ^= 1;
    assert!(matches!(load_bytes(&bad_magic), Err(PthError::BadMagic)));
    let mut p = Pickler::new();
    let not_magic = p.int(7).stop();
    assert!(matches!(load_bytes(&not_magic), Err(PthError::BadMagic)));
    // The version pickle follows the 15-byte magic pickle: BININT2 1001 (0x03e9) at bytes 18, 19.
    let mut bad_version = good.clone();
    assert_eq!(&bad_version[15..19], b"\x80\x02M\xe9");
    bad_version[18] = 0xea;
    assert!(matches!(load_bytes(&bad_version), Err(PthError::UnsupportedVersion { version: 1002 })));
}
