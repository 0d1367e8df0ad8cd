//! K.txt, poses and list files: round trips and bad inputs.

use std::path::{Path, PathBuf};

use glam::{DMat4, DQuat, DVec3};
use structmdc_features::*;

fn write(p: &Path, s: &str) {
    std::fs::write(p, s).unwrap();
}

#[test]
fn intrinsics_round_trip_and_void_style_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("K.txt");
    write_intrinsics(&p, &Intrinsics::VOID).unwrap();
    assert_eq!(read_intrinsics(&p).unwrap(), Intrinsics::VOID);
    // numpy.savetxt's default format.
    write(
        &p,
        "5.146380000000000337e+02 0.000000000000000000e+00 3.152670000000000100e+02\n\
         0.000000000000000000e+00 5.188580000000000610e+02 2.473580000000000041e+02\n\
         0.000000000000000000e+00 0.000000000000000000e+00 1.000000000000000000e+00\n",
    );
    let k = read_intrinsics(&p).unwrap();
    assert!((k.fx - 514.638).abs() < 1e-9 && (k.cy - 247.358).abs() < 1e-9);
}

#[test]
fn intrinsics_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("K.txt");
    write(&p, "500 0 320\n0 nan 240\n0 0 1\n");
    match read_intrinsics(&p) {
        Err(FeaturesError::NonFinite { what, .. }) => assert!(what.contains("K[1][1]"), "{what}"),
        other => panic!("{other:?}"),
    }
    write(&p, "500 0 320\n0 500 240\n0 0 2\n");
    assert!(matches!(read_intrinsics(&p), Err(FeaturesError::Invalid { .. })));
    write(&p, "-500 0 320\n0 500 240\n0 0 1\n");
    assert!(matches!(read_intrinsics(&p), Err(FeaturesError::Invalid { .. })));
    write(&p, "500 3 320\n0 500 240\n0 0 1\n");
    assert!(matches!(read_intrinsics(&p), Err(FeaturesError::Invalid { .. })));
    write(&p, "500 0 320\n0 500 240\n");
    assert!(matches!(read_intrinsics(&p), Err(FeaturesError::Invalid { .. })));
    write(&p, "500 0 320\n0 500 x\n0 0 1\n");
    assert!(matches!(read_intrinsics(&p), Err(FeaturesError::Parse { line: 2, .. })));
    let k = Intrinsics { fx: f64::INFINITY, ..Intrinsics::VOID };
    assert!(matches!(write_intrinsics(&p, &k), Err(FeaturesError::NonFinite { .. })));
}

fn sample_pose() -> Pose {
    let r = DQuat::from_euler(glam::EulerRot::YXZ, 0.3, -0.2, 1.1);
    Pose::new(DMat4::from_rotation_translation(r, DVec3::new(1.5, -2.25, 0.125)))
}

#[test]
fn pose_round_trip_4x4_and_3x4() {
    let dir = tempfile::tempdir().unwrap();
    let pose = sample_pose();
    let p4 = dir.path().join("p4.txt");
    write_pose(&p4, &pose).unwrap();
    assert_eq!(read_pose(&p4).unwrap(), pose);
    assert_eq!(std::fs::read_to_string(&p4).unwrap().lines().count(), 4);
    let p3 = dir.path().join("p3.txt");
    write_pose_3x4(&p3, &pose).unwrap();
    assert_eq!(std::fs::read_to_string(&p3).unwrap().lines().count(), 3);
    assert_eq!(read_pose(&p3).unwrap(), pose);
    // Row-major on disk: the translation is the last column.
    write(&p3, "1 0 0 5\n0 1 0 6\n0 0 1 7\n");
    assert_eq!(read_pose(&p3).unwrap().camera_to_world.w_axis.truncate(), DVec3::new(5.0, 6.0, 7.0));
}

#[test]
fn pose_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("p.txt");
    write(&p, "1 0 0 0\n0 1 0 inf\n0 0 1 0\n");
    match read_pose(&p) {
        Err(FeaturesError::NonFinite { what, .. }) => assert!(what.contains("pose[1][3]"), "{what}"),
        other => panic!("{other:?}"),
    }
    write(&p, "2 0 0 0\n0 1 0 0\n0 0 1 0\n"); // scaled
    assert!(matches!(read_pose(&p), Err(FeaturesError::Invalid { .. })));
    write(&p, "-1 0 0 0\n0 1 0 0\n0 0 1 0\n"); // reflection
    assert!(matches!(read_pose(&p), Err(FeaturesError::Invalid { .. })));
    write(&p, "1 0 0 0\n0 1 0 0\n0 0 1 0\n1 0 0 1\n"); // bad bottom row
    assert!(matches!(read_pose(&p), Err(FeaturesError::Invalid { .. })));
    write(&p, "1 0 0\n0 1 0\n0 0 1\n"); // 3x3
    assert!(read_pose(&p).is_err());
    // Within tolerance (float32-like noise) is accepted.
    write(&p, "1.0000001 0 0 0\n0 0.9999999 0 0\n0 0 1 0\n");
    assert!(read_pose(&p).is_ok());
}

#[test]
fn list_round_trip_and_both_resolutions() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let dd = root.join("void_150");
    for rel in ["data/a/image/1.5.png", "data/a/image/2.5.png"] {
        let f = dd.join(rel);
        std::fs::create_dir_all(f.parent().unwrap()).unwrap();
        write(&f, "");
    }
    let list = dd.join("train_image.txt");
    let entries = ["void_150/data/a/image/1.5.png", "void_150/data/a/image/2.5.png"];
    write_list(&list, &entries).unwrap();
    let raw = read_list_raw(&list).unwrap();
    assert_eq!(raw, entries.iter().map(PathBuf::from).collect::<Vec<_>>());
    let resolved = read_list(&list).unwrap();
    assert_eq!(resolved, vec![dd.join("data/a/image/1.5.png"), dd.join("data/a/image/2.5.png")]);
    check_list_entries_exist(&list, &resolved).unwrap();
    // Entries relative to void_150/ itself, with blank lines and CRLF.
    write(&list, "data/a/image/1.5.png\r\n\r\ndata/a/image/2.5.png\r\n");
    assert_eq!(read_list(&list).unwrap(), resolved);
}

#[test]
fn missing_list_entry_names_the_index() {
    let dir = tempfile::tempdir().unwrap();
    let dd = dir.path().join("void_150");
    std::fs::create_dir_all(dd.join("data")).unwrap();
    write(&dd.join("data/x.png"), "");
    let list = dd.join("train_image.txt");
    write_list(&list, &["void_150/data/x.png", "void_150/data/missing.png", "void_150/data/x.png"]).unwrap();
    let entries = read_list(&list).unwrap();
    match check_list_entries_exist(&list, &entries) {
        Err(FeaturesError::MissingListEntry { index: 1, entry, .. }) => {
            assert_eq!(entry, dir.path().join("void_150/data/missing.png"))
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn parallel_list_length_mismatch() {
    let a = Path::new("train_image.txt");
    let b = Path::new("train_sparse_depth.txt");
    check_equal_lengths(&[(a, 3), (b, 3)]).unwrap();
    match check_equal_lengths(&[(a, 3), (b, 3), (Path::new("train_ground_truth.txt"), 2)]) {
        Err(FeaturesError::ListLengthMismatch { found: 2, expected: 3, list, other }) => {
            assert_eq!(list, Path::new("train_ground_truth.txt"));
            assert_eq!(other, a);
        }
        other => panic!("{other:?}"),
    }
}
