//! A whole VoidWriter -> VoidDataset round trip, and the dataset's checks.

use glam::{DMat4, DVec3};
use structmdc_features::*;

struct Frame {
    image: RgbImage,
    sparse: DepthMap,
    valid: Mask,
    gt: DepthMap,
    pose: Pose,
}

fn frame(i: u32) -> Frame {
    let (w, h) = (32, 24);
    let image = RgbImage::from_fn(w, h, |x, y| image::Rgb([(x + i) as u8, y as u8, 7]));
    let mut gt = DepthMap::zeros(w, h);
    for (j, z) in gt.data.iter_mut().enumerate() {
        *z = (256 + j as u32 + i) as f32 / 256.0;
    }
    let mut sparse = DepthMap::zeros(w, h);
    sparse.set(i % w, 3, 2.5);
    sparse.set(5, 7, 1.25);
    let valid = Mask::from_depth(&sparse);
    let pose = Pose::new(DMat4::from_translation(DVec3::new(i as f64 * 0.5, 0.0, -1.0)));
    Frame { image, sparse, valid, gt, pose }
}

fn write_dataset(root: &std::path::Path) -> VoidWriterReport {
    let mut w = VoidWriter::new(root, 150).unwrap();
    let k2 = Intrinsics { fx: 30.0, fy: 31.0, cx: 15.5, cy: 11.5 };
    let plan = [
        (Split::Train, "seq_a", "1552097915.2416", Intrinsics::VOID.scaled(0.05, 0.05)),
        (Split::Train, "seq_b", "100.0", k2),
        (Split::Train, "seq_a", "1552097915.3416", Intrinsics::VOID.scaled(0.05, 0.05)),
        (Split::Test, "seq_c", "7.25", k2),
    ];
    for (i, (split, seq, ts, k)) in plan.iter().enumerate() {
        let f = frame(i as u32);
        let data = VoidSampleData {
            image: &f.image,
            sparse_depth: &f.sparse,
            validity_map: &f.valid,
            ground_truth: &f.gt,
            intrinsics: k,
            pose: &f.pose,
        };
        let s = w.write_sample(*split, seq, ts, &data).unwrap();
        assert_eq!(s.timestamp, *ts);
    }
    w.finish().unwrap()
}

#[test]
fn writer_then_dataset_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let report = write_dataset(root);
    assert_eq!((report.train_samples, report.test_samples), (3, 1));
    assert_eq!(report.sequences, vec!["seq_a", "seq_b", "seq_c"]);

    // Lists are relative to the folder holding void_150/, like the release.
    let list = std::fs::read_to_string(root.join("void_150/train_image.txt")).unwrap();
    assert_eq!(list.lines().next().unwrap(), "void_150/data/seq_a/image/1552097915.2416.png");
    for split in ["train", "test"] {
        for kind in VOID_LIST_KINDS {
            assert!(root.join(format!("void_150/{split}_{kind}.txt")).exists(), "{split}_{kind}");
        }
    }

    let ds = VoidDataset::open(root, 150).unwrap();
    assert_eq!(ds.train.len(), 3);
    assert_eq!(ds.test.len(), 1);
    let s0 = &ds.train[0];
    assert_eq!((s0.sequence.as_str(), s0.timestamp.as_str()), ("seq_a", "1552097915.2416"));
    assert_eq!(s0.image, root.join("void_150/data/seq_a/image/1552097915.2416.png"));
    assert_eq!(s0.intrinsics, root.join("void_150/data/seq_a/K.txt"));
    assert_eq!(read_intrinsics(&s0.intrinsics).unwrap(), Intrinsics::VOID.scaled(0.05, 0.05));
    for (i, s) in ds.train.iter().chain(&ds.test).enumerate() {
        let f = frame(i as u32);
        assert_eq!(read_rgb(&s.image).unwrap(), f.image);
        assert_eq!(read_depth_png(&s.sparse_depth).unwrap(), f.sparse);
        assert_eq!(read_validity_png(&s.validity_map).unwrap(), f.valid);
        assert_eq!(read_depth_png(&s.ground_truth).unwrap(), f.gt);
        assert_eq!(read_pose(s.absolute_pose.as_ref().unwrap()).unwrap(), f.pose);
    }
    let seqs = ds.sequences(Split::Train);
    assert_eq!(seqs.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), vec!["seq_a", "seq_b"]);
    assert_eq!(seqs[0].samples.iter().map(|s| s.timestamp.as_str()).collect::<Vec<_>>(), vec!["1552097915.2416", "1552097915.3416"]);
    // No temp files left anywhere.
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            assert!(!p.file_name().unwrap().to_str().unwrap().ends_with(".tmp"), "{}", p.display());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
}

#[test]
fn dataset_reports_missing_files_and_length_mismatch() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    write_dataset(root);
    // A missing file: open fails with its index, open_unchecked does not stat.
    std::fs::remove_file(root.join("void_150/data/seq_b/ground_truth/100.0.png")).unwrap();
    match VoidDataset::open(root, 150) {
        Err(FeaturesError::MissingListEntry { index: 1, list, .. }) => {
            assert!(list.ends_with("train_ground_truth.txt"))
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(VoidDataset::open_unchecked(root, 150).unwrap().train.len(), 3);
    // A shorter parallel list.
    let l = root.join("void_150/train_sparse_depth.txt");
    let text = std::fs::read_to_string(&l).unwrap();
    std::fs::write(&l, text.lines().take(2).collect::<Vec<_>>().join("\n")).unwrap();
    match VoidDataset::open_unchecked(root, 150) {
        Err(FeaturesError::ListLengthMismatch { found: 2, expected: 3, .. }) => {}
        other => panic!("{other:?}"),
    }
    // Shuffled parallel lists: the entries disagree on the frame.
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(&l, format!("{}\n{}\n{}\n", lines[1], lines[0], lines[2])).unwrap();
    assert!(matches!(VoidDataset::open_unchecked(root, 150), Err(FeaturesError::Invalid { .. })));
}

#[test]
fn writer_refuses_bad_samples() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = VoidWriter::new(dir.path(), 500).unwrap();
    let f = frame(0);
    let small = DepthMap::zeros(8, 8);
    let k = Intrinsics::VOID;
    let mut data = VoidSampleData {
        image: &f.image,
        sparse_depth: &small,
        validity_map: &f.valid,
        ground_truth: &f.gt,
        intrinsics: &k,
        pose: &f.pose,
    };
    assert!(matches!(w.write_sample(Split::Train, "s", "1", &data), Err(FeaturesError::WrongSize { .. })));
    data.sparse_depth = &f.sparse;
    assert!(w.write_sample(Split::Train, "a/b", "1", &data).is_err());
    assert!(w.write_sample(Split::Train, "s", "", &data).is_err());
    w.write_sample(Split::Train, "s", "1", &data).unwrap();
    let k2 = Intrinsics { fx: 1.0, ..k };
    data.intrinsics = &k2;
    assert!(w.write_sample(Split::Train, "s", "2", &data).is_err(), "intrinsics changed within a sequence");
    let r = w.finish().unwrap();
    assert_eq!((r.train_samples, r.test_samples), (1, 0));
    let ds = VoidDataset::open(dir.path(), 500).unwrap();
    assert_eq!(ds.train.len(), 1);
    assert!(ds.test.is_empty());
}

/// Entries that are absolute or go up with `..` must stay inside the data set root; a bad entry
/// fails its sample alone in `open_lenient`, and the whole open in `open` / `open_unchecked`.
#[test]
fn list_entries_outside_the_root_are_refused_per_sample() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("release");
    write_dataset(&root);
    // A file outside the root that an entry could point at.
    let outside = dir.path().join("elsewhere/seq_a/image");
    std::fs::create_dir_all(&outside).unwrap();
    std::fs::copy(root.join("void_150/data/seq_b/image/100.0.png"), outside.join("100.0.png")).unwrap();
    let list = root.join("void_150/train_image.txt");
    let text = std::fs::read_to_string(&list).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3);
    // Entry 1 climbs out with `..`; `..` that stays inside (entry 2) is fine.
    let escaped = "void_150/../../elsewhere/seq_b/image/100.0.png";
    let inside = lines[2].replace("void_150/data/", "void_150/data/seq_a/../");
    let edited = format!("{}\n{escaped}\n{inside}\n", lines[0]);
    std::fs::write(&list, &edited).unwrap();
    let e = VoidDataset::open_unchecked(&root, 150).unwrap_err();
    assert!(e.to_string().contains("lies outside the data set root"), "{e}");
    let (ds, bad) = VoidDataset::open_lenient(&root, 150).unwrap();
    assert_eq!(ds.train.len(), 2, "{bad:?}");
    assert_eq!(ds.test.len(), 1);
    assert_eq!(bad.len(), 1);
    assert_eq!((bad[0].split, bad[0].index), (Split::Train, 1));
    assert_eq!((bad[0].sequence.as_str(), bad[0].timestamp.as_str()), ("seq_b", "100.0"));
    assert!(bad[0].list.ends_with("train_image.txt"));
    assert!(bad[0].message.contains("outside the data set root"), "{}", bad[0].message);
    // An absolute entry outside the root, and one inside it.
    let abs_out = outside.join("100.0.png");
    let abs_in = root.join(lines[2]);
    std::fs::write(&list, format!("{}\n{}\n{}\n", lines[0], abs_out.display(), abs_in.display())).unwrap();
    let (ds, bad) = VoidDataset::open_lenient(&root, 150).unwrap();
    assert_eq!((ds.train.len(), bad.len()), (2, 1), "{bad:?}");
    assert_eq!(bad[0].index, 1);
    // A sample whose lists disagree is a bad entry too (not a failed open) in lenient mode.
    std::fs::write(&list, format!("{}\n{}\nvoid_150/data/seq_a/image/999.png\n", lines[0], lines[1])).unwrap();
    let (ds, bad) = VoidDataset::open_lenient(&root, 150).unwrap();
    assert_eq!((ds.train.len(), bad.len()), (2, 1), "{bad:?}");
    assert!(bad[0].message.contains("does not match image seq_a/999"), "{}", bad[0].message);
}
