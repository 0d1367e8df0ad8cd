//! NYUv2 (sparse-to-dense HDF5) on small files written with the same crate: frames from a tiny
//! synthetic set, stored channel-first as the release does.
#![cfg(feature = "hdf5")]

mod common;

use structmdc_features::{read_depth_png, read_intrinsics, read_rgb, Intrinsics, VoidDataset};
use structmdc_prepare::{prepare_nyu, read_nyu_h5, write_nyu_h5, PrepareNyuConfig, RunOptions, NYU_SIZE};

#[test]
fn nyu_h5_round_trip_and_prepare() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 5, 160, 120);
    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    // The release under src/ (an output folder beside it, not inside it).
    let base = dir.path().join("src");
    let root = base.join("nyudepthv2");
    let mut written = Vec::new();
    for (i, s) in ds.train.iter().enumerate() {
        let rgb = read_rgb(&s.image).unwrap();
        let mut depth = read_depth_png(&s.ground_truth).unwrap();
        depth.data[0] = f32::NAN; // the release has holes; NaN must become invalid (0)
        let path = if i < 3 {
            root.join("train/kitchen_0001").join(format!("{:05}.h5", [1, 6, 11][i]))
        } else {
            root.join("val/official").join(format!("{:05}.h5", i))
        };
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        write_nyu_h5(&path, &rgb, &depth).unwrap();
        let (r2, d2) = read_nyu_h5(&path).unwrap();
        assert_eq!(r2, rgb, "channel-first planes round-trip");
        assert_eq!(d2.data[0], 0.0);
        assert_eq!(&d2.data[1..], &depth.data[1..]);
        written.push((path, rgb));
    }
    // A file that is not HDF5 fails its frame, naming the file.
    let bad = root.join("train/kitchen_0001/00016.h5");
    std::fs::write(&bad, b"not an HDF5 file").unwrap();

    let out = dir.path().join("prepared");
    // The root may be the folder holding nyudepthv2/ or nyudepthv2/ itself.
    let cfg = PrepareNyuConfig {
        root: base.clone(),
        out: out.clone(),
        // The default is 5 (the authors' offset_idx); this scene has 4 files.
        offset: 1,
        run: RunOptions { progress: false, ..RunOptions::default() },
        ..PrepareNyuConfig::default()
    };
    let report = prepare_nyu(&cfg).unwrap();
    assert_eq!((report.prepared, report.failed), (5, 1), "{}", report.summary());
    assert_eq!(report.failures[0].file, bad);
    assert!(report.failures[0].message.contains("HDF5"), "{}", report.failures[0].message);
    assert_eq!((report.train_frames, report.test_frames), (4, 2));
    // Consecutive files of the scene, offset 1; (6, 11, 16) uses the bad file.
    assert_eq!(
        std::fs::read_to_string(out.join("train_triplets.txt")).unwrap(),
        "train_kitchen_0001/00001 train_kitchen_0001/00006 train_kitchen_0001/00011\n"
    );
    assert_eq!(std::fs::read_to_string(out.join("test_frames.txt")).unwrap(), "val_official/00003\nval_official/00004\n");
    let img = read_rgb(out.join("train_kitchen_0001/image/00006.png")).unwrap();
    assert_eq!(img, written[1].1);
    let gt = read_depth_png(out.join("val_official/ground_truth/00004.png")).unwrap();
    assert_eq!(gt.data[0], 0.0);
    let k = read_intrinsics(out.join("val_official/K.txt")).unwrap();
    let want = Intrinsics::NYU.scaled(160.0 / f64::from(NYU_SIZE[0]), 120.0 / f64::from(NYU_SIZE[1]));
    assert!((k.fx - want.fx).abs() < 1e-6 && (k.cx - want.cx).abs() < 1e-6);
    assert!(report.features.points + report.features.lines > 0);
    assert!(out.join("val_official/mesh_depth/00004.png").is_file());
    // Resume.
    assert_eq!(prepare_nyu(&cfg).unwrap().skipped, 5);
}
