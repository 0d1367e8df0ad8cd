//! Features JSON and CSV: round trips, the documented examples, bad inputs.

use structmdc_features::*;

fn frame() -> FrameFeatures {
    let mut f = FrameFeatures::new(640, 480, Intrinsics::VOID);
    f.points.push(PointFeature::new(10.5, 20.25, 1.375));
    f.points.push(PointFeature::new(-3.0, 700.0, 0.1 + 0.2)); // outside the image: kept
    f.points.push(PointFeature::new(1.0 / 3.0, 2.0 / 7.0, 4.0e-3));
    f.lines.push(LineFeature::new(PointFeature::new(100.0, 50.0, 2.0), PointFeature::new(300.125, 60.0, 3.5)));
    f
}

/// The fenced block after `marker` in the format doc.
fn doc_block(marker: &str, lang: &str) -> String {
    let doc = include_str!("../../../docs/features-format.md");
    let after = &doc[doc.find(marker).expect("marker in doc")..];
    let start = after.find(&format!("```{lang}\n")).expect("code block") + lang.len() + 4;
    let body = &after[start..];
    body[..body.find("```").unwrap()].to_string()
}

#[test]
fn json_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("f.json");
    write_features_json(&p, &frame()).unwrap();
    assert_eq!(read_features_json(&p).unwrap(), frame());
    let empty = FrameFeatures::new(64, 48, Intrinsics::VOID);
    write_features_json(&p, &empty).unwrap();
    assert_eq!(read_features_json(&p).unwrap(), empty);
    // One feature a line: easy to diff and grep.
    let text = features_to_json_string(&frame()).unwrap();
    assert_eq!(text.lines().filter(|l| l.trim_start().starts_with("{\"x\"")).count(), 3);
}

#[test]
fn documented_json_example_parses() {
    let f = parse_features_json(&doc_block("<!-- example-json -->", "json"), "doc.json").unwrap();
    assert_eq!((f.width, f.height), (640, 480));
    assert_eq!(f.points.len(), 3);
    assert_eq!(f.lines.len(), 2);
    assert_eq!(f.intrinsics, Intrinsics::VOID);
    assert_eq!(f.lines[1].z_e, 2.9);
}

#[test]
fn documented_csv_example_parses() {
    let f = parse_features_csv(&doc_block("<!-- example-csv -->", "text"), "doc.csv", 640, 480, Intrinsics::VOID).unwrap();
    let j = parse_features_json(&doc_block("<!-- example-json -->", "json"), "doc.json").unwrap();
    assert_eq!(f, j, "the doc's CSV and JSON examples describe the same frame");
}

#[test]
fn json_non_finite_values_name_the_feature_and_field() {
    let base = features_to_json_string(&frame()).unwrap();
    // Python's json.dump writes bare NaN / Infinity; serde_json writes null.
    for (from, to, expect) in [
        ("\"z\":1.375", "\"z\":NaN", "points[0].z"),
        ("\"y\":20.25", "\"y\":-Infinity", "points[0].y"),
        ("\"z_e\":3.5", "\"z_e\":null", "lines[0].z_e"),
        ("\"fx\":514.638", "\"fx\":Infinity", "intrinsics.fx"),
    ] {
        assert!(base.contains(from), "{from} in {base}");
        let text = base.replace(from, to);
        match parse_features_json(&text, "f.json") {
            Err(FeaturesError::NonFinite { what, path }) => {
                assert!(what.starts_with(expect), "{what}");
                assert_eq!(path, std::path::Path::new("f.json"));
            }
            other => panic!("{to}: {other:?}"),
        }
    }
    // "NaN" inside a string is not touched (it is then an unknown field, a JSON error).
    let text = base.replace("\"version\": 1,", "\"version\": 1, \"NaN\": 1,");
    assert!(matches!(parse_features_json(&text, "f.json"), Err(FeaturesError::Json { .. })));
    // Writing refuses non-finite values too.
    let mut f = frame();
    f.lines[0].y_s = f64::NAN;
    match write_features_json(std::env::temp_dir().join("never.json"), &f) {
        Err(FeaturesError::NonFinite { what, .. }) => assert!(what.starts_with("lines[0].y_s"), "{what}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn json_structural_errors() {
    let base = features_to_json_string(&frame()).unwrap();
    let cases = [
        (base.replace("\"width\": 640", "\"width\": 0"), "zero width"),
        (base.replace("\"version\": 1", "\"version\": 2"), "version"),
        (base.replace("\"fy\":518.858", "\"fy\":-518.858"), "negative fy"),
        (base.replace("\"x\":10.5,", ""), "missing x"),
        (base.replace("\"points\"", "\"point\""), "misspelt key"),
        (base[..base.len() / 2].to_string(), "truncated"),
    ];
    for (text, what) in cases {
        assert!(parse_features_json(&text, "f.json").is_err(), "{what} accepted");
    }
    // Missing points / lines mean none; `meta` is accepted and ignored.
    let f = parse_features_json(
        r#"{"version":1,"width":4,"height":3,"intrinsics":{"fx":1,"fy":1,"cx":0,"cy":0},"meta":{"slam":"VINS"}}"#,
        "f.json",
    )
    .unwrap();
    assert!(f.is_empty());
}

#[test]
fn csv_round_trip_and_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("f.csv");
    write_features_csv(&p, &frame()).unwrap();
    assert_eq!(read_features_csv(&p, 640, 480, Intrinsics::VOID).unwrap(), frame());
    let k = Intrinsics::VOID;
    let ok = "# comment\n\n p , 1, 2, 3 # trailing\nl,1,2,3,4,5,6\n";
    let f = parse_features_csv(ok, "f.csv", 64, 48, k).unwrap();
    assert_eq!(f.points, vec![PointFeature::new(1.0, 2.0, 3.0)]);
    assert_eq!(f.lines.len(), 1);
    match parse_features_csv("p,1,2,3\np,1,nan,3\n", "f.csv", 64, 48, k) {
        Err(FeaturesError::NonFinite { what, .. }) => assert!(what.contains("line 2 (point 1) field y"), "{what}"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(parse_features_csv("p,1,2\n", "f.csv", 64, 48, k), Err(FeaturesError::Parse { line: 1, .. })));
    assert!(matches!(parse_features_csv("\nq,1,2,3\n", "f.csv", 64, 48, k), Err(FeaturesError::Parse { line: 2, .. })));
    assert!(matches!(parse_features_csv("l,1,2,3,4,5,x\n", "f.csv", 64, 48, k), Err(FeaturesError::Parse { .. })));
    assert!(parse_features_csv("", "f.csv", 0, 48, k).is_err());
}
