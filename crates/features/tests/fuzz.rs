//! Fuzzing in `cargo test` (bounded cases, a few seconds): the features JSON / CSV parsers on
//! arbitrary bytes and on mutations of valid files, and the PNG / EXR readers on mutated valid
//! files. Any input gives `Ok` or a typed error, never a panic or an unbounded allocation.

use proptest::prelude::*;
use structmdc_features::*;

fn valid_frame() -> FrameFeatures {
    let mut ff = FrameFeatures::new(64, 48, Intrinsics::VOID.scaled(0.1, 0.1));
    ff.points = vec![PointFeature::new(1.0, 2.0, 3.0), PointFeature::new(60.5, 40.25, 0.5)];
    ff.lines = vec![LineFeature::new(PointFeature::new(0.0, 0.0, 1.0), PointFeature::new(63.0, 47.0, 2.0))];
    ff
}

/// One mutation of `base`: flip, set, insert or delete bytes, truncate, or splice a token.
fn mutate(base: &[u8], ops: &[(u8, usize, u8)]) -> Vec<u8> {
    let mut b = base.to_vec();
    for &(op, at, v) in ops {
        let i = if b.is_empty() { 0 } else { at % b.len() };
        match op % 6 {
            0 if !b.is_empty() => b[i] ^= 1 << (v % 8),
            1 if !b.is_empty() => b[i] = v,
            2 => b.insert(i.min(b.len()), v),
            3 if !b.is_empty() => {
                b.remove(i);
            }
            4 => b.truncate(i),
            _ => {
                let tokens: [&[u8]; 8] = [b"NaN", b"-1e400", b"4294967295", b"18446744073709551616", b"[", b"}", b"\"", b",,"];
                let t = tokens[v as usize % tokens.len()];
                let at = i.min(b.len());
                b.splice(at..at, t.iter().copied());
            }
        }
    }
    b
}

fn ops() -> impl Strategy<Value = Vec<(u8, usize, u8)>> {
    prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..8)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 600, ..ProptestConfig::default() })]

    #[test]
    fn features_json_parser_is_total_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = parse_features_json(&text, "fuzz.json");
        let _ = parse_features_csv(&text, "fuzz.csv", 64, 48, Intrinsics::VOID);
    }

    #[test]
    fn features_json_parser_is_total_on_mutated_valid_files(ops in ops()) {
        let base = features_to_json_string(&valid_frame()).unwrap();
        let text = String::from_utf8_lossy(&mutate(base.as_bytes(), &ops)).into_owned();
        if let Ok(ff) = parse_features_json(&text, "fuzz.json") {
            // Whatever parses is a valid frame.
            validate_frame(&ff, "fuzz.json").unwrap();
        }
    }

    #[test]
    fn features_csv_parser_is_total_on_mutated_valid_files(ops in ops()) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.csv");
        write_features_csv(&p, &valid_frame()).unwrap();
        let base = std::fs::read(&p).unwrap();
        let text = String::from_utf8_lossy(&mutate(&base, &ops)).into_owned();
        if let Ok(ff) = parse_features_csv(&text, "fuzz.csv", 64, 48, Intrinsics::VOID) {
            validate_frame(&ff, "fuzz.csv").unwrap();
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Mutated depth, validity and RGB PNGs and depth EXRs: a decoded image has the header's size,
    /// anything else is a typed error naming the file.
    #[test]
    fn image_readers_are_total_on_mutated_valid_files(ops in ops(), kind in 0u8..4) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(["d.png", "v.png", "rgb.png", "d.exr"][kind as usize]);
        let mut depth = DepthMap::zeros(8, 6);
        depth.set(3, 2, 1.5);
        match kind {
            0 => write_depth_png(&p, &depth).unwrap(),
            1 => write_validity_png(&p, &Mask::from_depth(&depth)).unwrap(),
            2 => write_rgb(&p, &RgbImage::new(8, 6)).unwrap(),
            _ => write_depth_exr(&p, &depth).unwrap(),
        }
        let bytes = mutate(&std::fs::read(&p).unwrap(), &ops);
        std::fs::write(&p, bytes).unwrap();
        let size = match kind {
            0 => read_depth_png(&p).map(|d| (d.width, d.height, d.data.len())),
            1 => read_validity_png(&p).map(|m| (m.width, m.height, m.data.len())),
            2 => read_rgb(&p).map(|i| (i.width(), i.height(), (i.width() * i.height()) as usize)),
            _ => read_depth_exr(&p).map(|d| (d.width, d.height, d.data.len())),
        };
        match size {
            Ok((w, h, n)) => prop_assert_eq!(n, w as usize * h as usize),
            Err(e) => prop_assert!(e.to_string().contains(&p.display().to_string()), "{}", e),
        }
    }
}
