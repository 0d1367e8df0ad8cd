//! Round trips and bad-input cases of the PNG and EXR readers/writers.

use image::{ImageBuffer, Luma, Rgb, RgbImage, Rgba};
use proptest::prelude::*;
use structmdc_features::*;

fn ramp_depth(w: u32, h: u32) -> DepthMap {
    let mut d = DepthMap::zeros(w, h);
    for y in 0..h {
        for x in 0..w {
            // Multiples of 1/256 m, plus invalid pixels on a diagonal.
            let z = if x == y { 0.0 } else { (1 + x + 7 * y) as f32 / 256.0 };
            d.set(x, y, z);
        }
    }
    d
}

#[test]
fn depth_png_round_trip_is_exact_on_the_1_256_grid() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.png");
    let d = ramp_depth(64, 48);
    write_depth_png(&p, &d).unwrap();
    let back = read_depth_png(&p).unwrap();
    assert_eq!(back, d);
    assert_eq!(read_depth_png_sized(&p, 64, 48).unwrap(), d);
}

#[test]
fn depth_png_rounds_and_clamps() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.png");
    let d = DepthMap::from_vec(6, 1, vec![1.0 + 0.6 / 256.0, 300.0, -1.0, f32::NAN, 0.001, f32::INFINITY]);
    write_depth_png(&p, &d).unwrap();
    let back = read_depth_png(&p).unwrap();
    assert_eq!(back.data, vec![1.0 + 1.0 / 256.0, 65535.0 / 256.0, 0.0, 0.0, 0.0, 65535.0 / 256.0]);
    assert_eq!(depth_to_png_value(255.99), 65533);
    assert_eq!(depth_to_png_value(256.0), 65535);
    assert_eq!(depth_to_png_value(0.5 / 256.0), 1); // round half away from zero
}

#[test]
fn depth_png_wrong_size() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.png");
    write_depth_png(&p, &ramp_depth(64, 48)).unwrap();
    match read_depth_png_sized(&p, 640, 480) {
        Err(FeaturesError::WrongSize { expected_w: 640, expected_h: 480, found_w: 64, found_h: 48, .. }) => {}
        other => panic!("expected WrongSize, got {other:?}"),
    }
}

#[test]
fn eight_bit_depth_png_is_wrong_format_naming_the_bit_depth() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d8.png");
    ImageBuffer::<Luma<u8>, Vec<u8>>::from_pixel(8, 8, Luma([3])).save(&p).unwrap();
    let err = read_depth_png(&p).unwrap_err();
    match &err {
        FeaturesError::WrongFormat { found, .. } => assert!(found.contains("8-bit"), "{found}"),
        other => panic!("expected WrongFormat, got {other:?}"),
    }
    assert!(err.to_string().contains("d8.png"), "{err}");
    // RGB is refused too.
    let q = dir.path().join("rgb.png");
    RgbImage::from_pixel(8, 8, Rgb([1, 2, 3])).save(&q).unwrap();
    assert!(matches!(read_depth_png(&q), Err(FeaturesError::WrongFormat { .. })));
}

#[test]
fn truncated_png_is_a_decode_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.png");
    write_depth_png(&p, &ramp_depth(64, 48)).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    for cut in [bytes.len() / 2, 40, 10] {
        let t = dir.path().join(format!("trunc{cut}.png"));
        std::fs::write(&t, &bytes[..cut]).unwrap();
        let err = read_depth_png(&t).unwrap_err();
        assert!(matches!(err, FeaturesError::Decode { .. }), "cut {cut}: {err:?}");
        assert!(err.to_string().contains(&format!("trunc{cut}.png")), "{err}");
    }
    let missing = read_depth_png(dir.path().join("nope.png")).unwrap_err();
    assert!(matches!(missing, FeaturesError::Io { .. }) && missing.to_string().contains("nope.png"));
}

#[test]
fn validity_png_round_trip_writes_exactly_0_and_256() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.png");
    let mut m = Mask::empty(64, 48);
    for i in (0..m.data.len()).step_by(7) {
        m.data[i] = true;
    }
    write_validity_png(&p, &m).unwrap();
    assert_eq!(read_validity_png(&p).unwrap(), m);
    // The stored values, read raw, are exactly {0, 256}.
    let raw = image::open(&p).unwrap().into_luma16();
    for (px, &valid) in raw.pixels().zip(&m.data) {
        assert_eq!(px.0[0], if valid { 256 } else { 0 });
    }
    assert!(matches!(read_validity_png_sized(&p, 64, 47), Err(FeaturesError::WrongSize { .. })));
}

#[test]
fn validity_reader_accepts_any_nonzero_and_8_bit_masks() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.png");
    let img = ImageBuffer::<Luma<u16>, Vec<u16>>::from_raw(4, 1, vec![0, 1, 256, 65535]).unwrap();
    img.save(&p).unwrap();
    assert_eq!(read_validity_png(&p).unwrap().data, vec![false, true, true, true]);
    let q = dir.path().join("m.png");
    let mut m = Mask::empty(5, 3);
    m.set(4, 2, true);
    m.set(0, 1, true);
    write_mask_png8(&q, &m).unwrap();
    let raw = image::open(&q).unwrap();
    assert_eq!(raw.color(), image::ColorType::L8);
    assert_eq!(raw.into_luma8().get_pixel(4, 2).0[0], 255);
    assert_eq!(read_validity_png(&q).unwrap(), m);
    assert_eq!(m.count(), 2);
}

#[test]
fn rgb_round_trip_and_conversions() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("i.png");
    let img = RgbImage::from_fn(64, 48, |x, y| Rgb([x as u8, y as u8, (x * y) as u8]));
    write_rgb(&p, &img).unwrap();
    assert_eq!(read_rgb(&p).unwrap(), img);
    assert!(matches!(read_rgb_sized(&p, 48, 64), Err(FeaturesError::WrongSize { .. })));
    // RGBA drops alpha, gray replicates.
    let q = dir.path().join("rgba.png");
    ImageBuffer::<Rgba<u8>, Vec<u8>>::from_pixel(2, 2, Rgba([10, 20, 30, 40])).save(&q).unwrap();
    assert_eq!(read_rgb(&q).unwrap().get_pixel(1, 1).0, [10, 20, 30]);
    let g = dir.path().join("gray.png");
    ImageBuffer::<Luma<u8>, Vec<u8>>::from_pixel(2, 2, Luma([77])).save(&g).unwrap();
    assert_eq!(read_rgb(&g).unwrap().get_pixel(0, 0).0, [77, 77, 77]);
    // A 16-bit depth PNG is not an image.
    let d = dir.path().join("d.png");
    write_depth_png(&d, &ramp_depth(4, 4)).unwrap();
    match read_rgb(&d) {
        Err(FeaturesError::WrongFormat { found, .. }) => assert!(found.contains("16-bit"), "{found}"),
        other => panic!("expected WrongFormat, got {other:?}"),
    }
}

#[test]
fn writers_refuse_inconsistent_buffers() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.png");
    let d = DepthMap { width: 4, height: 4, data: vec![1.0; 15] };
    assert!(matches!(write_depth_png(&p, &d), Err(FeaturesError::Invalid { .. })));
    assert!(!p.exists());
    let m = Mask { width: 0, height: 4, data: vec![] };
    assert!(write_validity_png(&p, &m).is_err());
}

#[test]
fn exr_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.exr");
    let mut d = DepthMap::zeros(64, 48);
    for (i, z) in d.data.iter_mut().enumerate() {
        *z = if i % 5 == 0 { 0.0 } else { (i as f32).sqrt() * 0.0123 + 1e-7 };
    }
    write_depth_exr(&p, &d).unwrap();
    let back = read_depth_exr(&p).unwrap();
    assert_eq!((back.width, back.height), (64, 48));
    assert!(back.data.iter().zip(&d.data).all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
fn exr_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("d.exr");
    write_depth_exr(&p, &ramp_depth(16, 8)).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let t = dir.path().join("t.exr");
    std::fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
    let err = read_depth_exr(&t).unwrap_err();
    assert!(matches!(err, FeaturesError::Decode { .. }) && err.to_string().contains("t.exr"), "{err}");
    // A PNG is not an EXR.
    let png = dir.path().join("d.png");
    write_depth_png(&png, &ramp_depth(4, 4)).unwrap();
    assert!(matches!(read_depth_exr(&png), Err(FeaturesError::Decode { .. })));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn depth_png_round_trip_error_at_most_half_a_step(
        w in 1u32..12, h in 1u32..12, seed in proptest::collection::vec(1e-6f32..254.999f32, 144)
    ) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        let data: Vec<f32> = seed.iter().take((w * h) as usize).copied().collect();
        let d = DepthMap::from_vec(w, h, data);
        write_depth_png(&p, &d).unwrap();
        let back = read_depth_png(&p).unwrap();
        for (a, b) in back.data.iter().zip(&d.data) {
            prop_assert!((f64::from(*a) - f64::from(*b)).abs() <= 1.0 / 512.0 + 1e-9, "{a} vs {b}");
        }
    }
}
