//! The sketch job never writes over its inputs.

use structmdc_features::{write_features_json, write_rgb, FeaturesError, FrameFeatures, Intrinsics, PointFeature, RgbImage};
use structmdc_raster::{run_sketch, RasterError, SketchJob, SKETCH_OUTPUT_NAMES};

fn inputs(dir: &std::path::Path, image_name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let mut ff = FrameFeatures::new(32, 24, Intrinsics::VOID.scaled(0.05, 0.05));
    ff.points = vec![
        PointFeature::new(0.0, 0.0, 2.0),
        PointFeature::new(31.0, 0.0, 2.0),
        PointFeature::new(0.0, 23.0, 2.0),
        PointFeature::new(31.0, 23.0, 2.0),
    ];
    let img = dir.join(image_name);
    std::fs::create_dir_all(img.parent().unwrap()).unwrap();
    write_rgb(&img, &RgbImage::new(32, 24)).unwrap();
    let feat = dir.join("features.json");
    write_features_json(&feat, &ff).unwrap();
    (img, feat)
}

#[test]
fn an_output_file_that_is_an_input_is_refused_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    // The image is `out/preview.png`: the sketch would replace it with the preview.
    let (img, feat) = inputs(dir.path(), "out/preview.png");
    let before = std::fs::read(&img).unwrap();
    let job = SketchJob::new(&img, &feat, dir.path().join("out"));
    let e = run_sketch(&job).unwrap_err();
    assert!(matches!(e, RasterError::Features(FeaturesError::OutputOverInput(_))), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("preview.png") && msg.contains("is the input image"), "{msg}");
    assert_eq!(std::fs::read(&img).unwrap(), before);
    assert_eq!(std::fs::read_dir(dir.path().join("out")).unwrap().count(), 1, "nothing written");
    // The features file as the output folder.
    let job = SketchJob::new(&img, &feat, &feat);
    assert!(matches!(run_sketch(&job), Err(RasterError::Features(FeaturesError::OutputOverInput(_)))));
    // Inputs beside the outputs (`--out .`) are fine when no output replaces one.
    let (img, feat) = inputs(dir.path(), "frame.png");
    let r = run_sketch(&SketchJob::new(&img, &feat, dir.path())).unwrap();
    assert_eq!(r.outputs.len(), SKETCH_OUTPUT_NAMES.len());
    assert!(img.is_file() && feat.is_file());
}
