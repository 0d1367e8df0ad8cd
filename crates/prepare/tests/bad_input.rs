//! Bad frames are recorded (file + message) and skipped; the rest are prepared. Resumption skips
//! done frames, retries failed ones, and a changed configuration re-prepares everything.

mod common;

use std::path::Path;

use structmdc_features::{write_depth_png, write_rgb, DepthMap, RgbImage, VoidDataset};
#[cfg(not(feature = "hdf5"))]
use structmdc_prepare::{prepare_nyu, PrepareNyuConfig};
use structmdc_prepare::{prepare_void, FillMode, PrepareError};

fn write_gray8(path: &Path, w: u32, h: u32) {
    let img = image::GrayImage::from_pixel(w, h, image::Luma([7u8]));
    img.save(path).unwrap();
}

#[test]
fn bad_frames_are_recorded_and_the_others_prepared() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 6, 160, 120);
    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    let s = &ds.train;
    // Frame 0 stays good (it also sets the expected size). 1: truncated image PNG; 2: 8-bit
    // ground truth; 3: ground truth named in the list but missing; 4: image of the wrong size.
    let bytes = std::fs::read(&s[1].image).unwrap();
    std::fs::write(&s[1].image, &bytes[..bytes.len() / 2]).unwrap();
    write_gray8(&s[2].ground_truth, 160, 120);
    std::fs::remove_file(&s[3].ground_truth).unwrap();
    write_rgb(&s[4].image, &RgbImage::new(80, 60)).unwrap();

    let out = dir.path().join("prepared");
    let cfg = common::void_cfg(&synth.root, &out, 1);
    let report = prepare_void(&cfg).unwrap();
    assert_eq!((report.failed, report.prepared), (4, 2), "{}", report.summary());
    let by_ts = |i: usize| report.failures.iter().find(|f| f.timestamp == s[i].timestamp).unwrap();
    let cases = [
        (1, &s[1].image, "truncated"),
        (2, &s[2].ground_truth, "8-bit"),
        (3, &s[3].ground_truth, "No such file"),
        (4, &s[4].image, "80x60"),
    ];
    for (i, file, what) in cases {
        let f = by_ts(i);
        assert_eq!(&f.file, file, "frame {i}: {f:?}");
        assert!(f.message.contains(&file.display().to_string()), "frame {i} message names the file: {}", f.message);
        assert!(f.message.contains(what), "frame {i} message says {what:?}: {}", f.message);
        assert_eq!(f.sequence, s[i].sequence);
    }
    // Good frames are complete; failed ones leave no stamp, and no triplet uses them.
    for i in [0, 5] {
        for p in common::frame_outputs(&out, &s[i].sequence, &s[i].timestamp) {
            assert!(p.is_file(), "{}", p.display());
        }
    }
    assert_eq!(report.train_triplets, 0, "every triplet of 6 frames with offset 1 touches a failed frame");
    let test = std::fs::read_to_string(out.join("test_frames.txt")).unwrap();
    assert_eq!(test.lines().count(), 2);
    let manifest: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["failed"], 4);
    assert_eq!(manifest["failures"].as_array().unwrap().len(), 4);

    // Resume: the good frames are skipped, the bad ones retried (and fail again).
    let again = prepare_void(&cfg).unwrap();
    assert_eq!((again.skipped, again.prepared, again.failed), (2, 0, 4));
    // Fix frame 3 and resume: it alone is prepared.
    write_depth_png(&s[3].ground_truth, &DepthMap::from_vec(160, 120, vec![2.0; 160 * 120])).unwrap();
    let fixed = prepare_void(&cfg).unwrap();
    assert_eq!((fixed.skipped, fixed.prepared, fixed.failed), (2, 1, 3));
}

#[test]
fn second_run_skips_everything_and_a_changed_config_reprepares() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 2, 3, 160, 120);
    let out = dir.path().join("prepared");
    let mut cfg = common::void_cfg(&synth.root, &out, 1);
    let first = prepare_void(&cfg).unwrap();
    assert_eq!((first.prepared, first.skipped), (6, 0));
    let second = prepare_void(&cfg).unwrap();
    assert_eq!((second.prepared, second.skipped, second.failed), (0, 6, 0));
    // Totals come back from the stamps, so the manifest of a resumed run still counts every frame.
    assert_eq!(second.features, first.features);
    assert_eq!(second.train_triplets, first.train_triplets);
    // Threads, limit-free options and the triplet offset do not touch per-frame outputs.
    cfg.run.threads = Some(1);
    cfg.offset = 2;
    assert_eq!(prepare_void(&cfg).unwrap().skipped, 6);
    // A deleted output re-prepares its frame only.
    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    let s0 = &ds.train[0];
    std::fs::remove_file(out.join(&s0.sequence).join("mesh_depth").join(format!("{}.png", s0.timestamp))).unwrap();
    let one = prepare_void(&cfg).unwrap();
    assert_eq!((one.prepared, one.skipped), (1, 5));
    // A changed configuration re-prepares every frame.
    cfg.mode = FillMode::ImageLinear;
    let changed = prepare_void(&cfg).unwrap();
    assert_eq!((changed.prepared, changed.skipped), (6, 0));
    assert_ne!(changed.config_hash, first.config_hash);
    cfg.detect.budget.max_features = Some(40);
    let budget = prepare_void(&cfg).unwrap();
    assert_eq!((budget.prepared, budget.skipped), (6, 0));
    assert_eq!(budget.budget.max_features, Some(40));
    let pf = &budget.features.per_frame;
    assert!(pf.points.max <= 40 + 40 && pf.lines.max <= 40, "{pf:?}");
    assert!(pf.input_points.max + pf.input_lines.max <= 2 * 40 && pf.input_points.total + pf.input_lines.total <= 6 * 40);
}

#[test]
fn a_missing_release_is_an_error_of_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = common::void_cfg(&dir.path().join("nowhere"), &dir.path().join("out"), 1);
    let e = prepare_void(&cfg).unwrap_err();
    assert!(e.to_string().contains("train_image.txt"), "{e}");
    let mut zero = cfg.clone();
    zero.offset = 0;
    assert!(matches!(prepare_void(&zero), Err(PrepareError::Config(m)) if m.contains("offset")));
}

#[cfg(not(feature = "hdf5"))]
#[test]
fn nyu_without_the_hdf5_feature_says_what_to_do() {
    let e = prepare_nyu(&PrepareNyuConfig::default()).unwrap_err();
    assert!(matches!(e, PrepareError::Hdf5Unavailable));
    let msg = e.to_string();
    assert!(msg.contains("libhdf5-dev") && msg.contains("`hdf5` feature"), "{msg}");
}
