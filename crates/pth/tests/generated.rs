//! The small checkpoints tests/fixtures/make_fixtures.py wrote with torch 2.11: every storage type,
//! views of a shared storage, protocol 4, Python values besides tensors. Each in both formats.

mod common;

use common::fixture;
use structmdc_pth::{load, DType, Tensor, Value};

fn tensor<'a>(v: &'a Value, name: &str) -> &'a Tensor {
    v.get(name).and_then(Value::as_tensor).unwrap_or_else(|| panic!("no tensor {name}"))
}

fn check_dtypes(v: &Value) {
    let names: Vec<&str> = v.as_dict().unwrap().iter().map(|(k, _)| k.as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "float32", "float64", "float16", "bfloat16", "int64", "int32", "int16", "int8", "uint8", "bool", "matrix",
            "scalar", "empty"
        ],
        "an OrderedDict keeps its order"
    );

    let t = tensor(v, "float32");
    assert_eq!((t.dtype(), t.shape()), (DType::Float32, &[8][..]));
    let expected = [0.0, -0.0, 1.5, -2.25, f32::MAX, f32::from_bits(1), f32::INFINITY, f32::NEG_INFINITY];
    let bits: Vec<u32> = t.to_f32_vec().iter().map(|x| x.to_bits()).collect();
    assert_eq!(bits, expected.map(f32::to_bits));

    let t = tensor(v, "float64");
    assert_eq!(t.dtype(), DType::Float64);
    assert_eq!(t.to_f64_vec(), [0.1, -1e300, f64::from_bits(1), 2f64.powi(60)]);

    let t = tensor(v, "float16");
    assert_eq!(t.dtype(), DType::Float16);
    let raw: Vec<u16> = t.data().chunks(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect();
    assert_eq!(raw, [0x3c00, 0xc000, 0x7bff, 0x0001, 0x3555, 0x7c00]);
    assert_eq!(t.to_f32_vec(), [1.0, -2.0, 65504.0, 2f32.powi(-24), 1365.0 / 4096.0, f32::INFINITY]);

    let t = tensor(v, "bfloat16");
    assert_eq!(t.dtype(), DType::BFloat16);
    assert_eq!(t.to_f32_vec(), [1.0, -3.0, 0.5, f32::from_bits(0x7f7f_0000)]);

    let ints = |name: &str, dtype: DType| {
        let t = tensor(v, name);
        assert_eq!(t.dtype(), dtype, "{name}");
        assert!(!t.dtype().is_float());
        t.to_i64_vec().unwrap()
    };
    assert_eq!(ints("int64", DType::Int64), [0, -1, 1 << 62, i64::MIN, i64::MAX]);
    assert_eq!(ints("int32", DType::Int32), [7, i64::from(i32::MIN), i64::from(i32::MAX)]);
    assert_eq!(ints("int16", DType::Int16), [-32768, 32767, 5]);
    assert_eq!(ints("int8", DType::Int8), [-128, 127, -1]);
    assert_eq!(ints("uint8", DType::UInt8), [0, 255, 128]);
    assert_eq!(ints("bool", DType::Bool), [1, 0, 1, 1]);
    assert_eq!(tensor(v, "bool").to_f32_vec(), [1.0, 0.0, 1.0, 1.0]);
    assert_eq!(tensor(v, "int32").to_f32_vec(), [7.0, -2147483648.0, 2147483648.0]);
    assert_eq!(tensor(v, "float32").to_i64_vec(), None);

    let t = tensor(v, "matrix");
    assert_eq!(t.shape(), [2, 3]);
    assert_eq!(t.to_f32_vec(), [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    let t = tensor(v, "scalar");
    assert_eq!((t.shape(), t.numel()), (&[][..], 1));
    assert_eq!(t.to_f32_vec(), [2.5]);
    let t = tensor(v, "empty");
    assert_eq!((t.shape(), t.numel(), t.data().len()), (&[0, 3][..], 0, 0));
}

#[test]
fn every_dtype_is_exact_in_the_zip_format() {
    check_dtypes(&load(&fixture("dtypes.pth")).unwrap());
}

#[test]
fn every_dtype_is_exact_in_the_legacy_format() {
    check_dtypes(&load(&fixture("dtypes-legacy.pth")).unwrap());
}

fn check_views(v: &Value) {
    let values = |name: &str, shape: &[usize]| {
        let t = tensor(v, name);
        assert_eq!(t.shape(), shape, "{name}");
        t.to_f32_vec().into_iter().map(|x| x as usize).collect::<Vec<usize>>()
    };
    let base = values("base", &[4, 6]);
    assert_eq!(base, (0..24).collect::<Vec<_>>());
    // base.t(): stride (1, 6) on the shared storage.
    let expected: Vec<usize> = (0..6).flat_map(|j| (0..4).map(move |i| 6 * i + j)).collect();
    assert_eq!(values("transposed", &[6, 4]), expected);
    // base[1:3, 2:5]: storage offset 8.
    assert_eq!(values("block", &[2, 3]), [8, 9, 10, 14, 15, 16]);
    // base[:, ::2]: stride (6, 2).
    assert_eq!(values("every_other_column", &[4, 3]), [0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22]);
    assert_eq!(values("tail", &[14]), (10..24).collect::<Vec<_>>());
    assert_eq!(values("column", &[4]), [5, 11, 17, 23]);
    // reshape(2, 3, 4).permute(2, 0, 1): element [a][b][c] is base's 12b + 4c + a.
    let expected: Vec<usize> =
        (0..4).flat_map(|a| (0..2).flat_map(move |b| (0..3).map(move |c| 12 * b + 4 * c + a))).collect();
    assert_eq!(values("permuted", &[4, 2, 3]), expected);
    // A stride of 0 repeats the element.
    assert_eq!(values("expanded", &[2, 3]), [7, 7, 7, 8, 8, 8]);
}

#[test]
fn views_of_a_shared_storage_are_materialised_in_the_zip_format() {
    check_views(&load(&fixture("views.pth")).unwrap());
}

#[test]
fn views_of_a_shared_storage_are_materialised_in_the_legacy_format() {
    check_views(&load(&fixture("views-legacy.pth")).unwrap());
}

#[test]
fn protocol_4_files_read_the_same_as_protocol_2() {
    let p2 = load(&fixture("views.pth")).unwrap();
    for name in ["views-protocol4.pth", "views-protocol4-legacy.pth"] {
        let p4 = load(&fixture(name)).unwrap();
        check_views(&p4);
        assert_eq!(p4, p2, "{name}");
    }
}

fn check_misc(v: &Value) {
    assert_eq!(v.get("int"), Some(&Value::Int(12_345_678_901)));
    assert_eq!(v.get("negative").and_then(Value::as_int), Some(-7));
    assert_eq!(v.get("float").and_then(Value::as_float), Some(0.25));
    assert_eq!(v.get("true").and_then(Value::as_bool), Some(true));
    assert_eq!(v.get("none"), Some(&Value::None));
    assert_eq!(v.get("text").and_then(Value::as_str), Some("h\u{e9}llo, \u{4e16}\u{754c}"));
    // Protocol 2 writes bytes as `_codecs.encode('\x00\x01\xff', 'latin1')`.
    assert_eq!(v.get("bytes"), Some(&Value::Bytes(vec![0, 1, 255])));
    let list = Value::List(vec![
        Value::Int(1),
        Value::List(vec![Value::Int(2), Value::List(vec![Value::Int(3)])]),
        Value::Tuple(vec![Value::Int(4), Value::Int(5)]),
    ]);
    assert_eq!(v.get("list"), Some(&list));
    // nn.Parameter: `_rebuild_parameter(data, requires_grad=True, hooks)`.
    let p = tensor(v, "parameter");
    assert!(p.requires_grad());
    assert_eq!(p.to_f32_vec(), [1.0, 2.0]);
    // A module's state dict: an OrderedDict with `_metadata` set by BUILD.
    let sd = v.get("state_dict").unwrap().as_state_dict().unwrap();
    let names: Vec<&str> = sd.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["weight", "bias"]);
    assert_eq!(sd[0].1.shape(), [2, 3]);
    assert_eq!(sd[0].1.to_f32_vec(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert!(!sd[0].1.requires_grad());
    assert_eq!(sd[1].1.to_f32_vec(), [-1.0, 1.0]);
    // `tensors` walks everything, naming by path.
    let all: Vec<String> = structmdc_pth::tensors(v).into_iter().map(|(n, _)| n).collect();
    assert_eq!(all, ["parameter", "state_dict.weight", "state_dict.bias"]);
}

#[test]
fn python_values_parameters_and_state_dicts_in_the_zip_format() {
    check_misc(&load(&fixture("misc.pth")).unwrap());
}

#[test]
fn python_values_parameters_and_state_dicts_in_the_legacy_format() {
    check_misc(&load(&fixture("misc-legacy.pth")).unwrap());
}

#[test]
fn deflated_entries_read_like_stored_ones() {
    // torch stores its entries; a re-zipped checkpoint may deflate them.
    let bytes = common::fixture_bytes("views.pth");
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(&bytes[..])).unwrap();
    let mut entries = Vec::new();
    for i in 0..archive.len() {
        let mut f = archive.by_index(i).unwrap();
        let mut data = Vec::new();
        std::io::Read::read_to_end(&mut f, &mut data).unwrap();
        entries.push((f.name().to_owned(), data));
    }
    let refs: Vec<(&str, &[u8])> = entries.iter().map(|(n, d)| (n.as_str(), d.as_slice())).collect();
    let deflated = common::zip_file(&refs, true);
    let v = structmdc_pth::load_bytes(&deflated).unwrap();
    check_views(&v);
}
