//! `prepare_void_authors` on a tiny fake `void_parsed_line` tree (the authors' processed VOID): their
//! setup's triplets and splits, K shifted by the crop margin, their mesh depth and validity maps
//! carried byte for byte, features recovered from their validity pixels, the manifest marked for the
//! release mesh, and bad list entries failing their frame alone.

use std::path::{Path, PathBuf};

use structmdc_features::{
    read_depth_png, read_features_json, read_intrinsics, write_depth_png, write_rgb, write_validity_png, DepthMap, Mask, RgbImage,
};
use structmdc_prepare::{prepare_void_authors, PrepareReport, PrepareVoidAuthorsConfig, RunOptions, AUTHORS_CROPPED_MARGIN};

const W: u32 = 64;
const H: u32 = 48;
/// Frames in each sequence folder.
const N_TRAIN: usize = 20;
const N_TEST: usize = 10;
const TRAIN_SEQ: &str = "living_room1";
const TEST_SEQ: &str = "mechanical_lab3";
/// The isolated feature pixels and the drawn line (a row run) of every frame.
const POINTS: [(u32, u32); 4] = [(10, 10), (50, 8), (6, 40), (58, 42)];
const LINE_ROW: u32 = 30;
const LINE_X: std::ops::RangeInclusive<u32> = 12..=40;

/// VOID-like timestamps, in file-name order as in time order.
fn ts(i: usize) -> String {
    format!("15520979{i:02}.2416")
}

/// A plane: inverse depth affine in the pixel coordinates (so a row of it is a straight 3D segment).
fn plane(x: u32, y: u32, i: usize) -> f32 {
    (1.0 / (0.3 + 0.004 * f64::from(x) + 0.002 * f64::from(y) + 0.001 * i as f64)) as f32
}

/// One frame of their layout: image, ground truth, their mesh depth (0 outside a "hull", the plane
/// inside, feature pixels holding their depth) and validity map (the feature pixels).
fn write_frame(seq_dir: &Path, i: usize) {
    let t = ts(i);
    let img = RgbImage::from_fn(W, H, |x, y| image::Rgb([(x * 4 + i as u32) as u8, (y * 5) as u8, ((x + y) * 2) as u8]));
    write_rgb(seq_dir.join("image").join(format!("{t}.png")), &img).unwrap();
    let mut gt = DepthMap::zeros(W, H);
    let mut mesh = DepthMap::zeros(W, H);
    for y in 0..H {
        for x in 0..W {
            gt.set(x, y, plane(x, y, i));
            if (4..60).contains(&x) && (4..46).contains(&y) {
                mesh.set(x, y, plane(x, y, i));
            }
        }
    }
    let mut validity = Mask::empty(W, H);
    for &(x, y) in &POINTS {
        validity.set(x, y, true);
    }
    for x in LINE_X {
        validity.set(x, LINE_ROW, true);
    }
    write_depth_png(seq_dir.join("ground_truth").join(format!("{t}.png")), &gt).unwrap();
    write_depth_png(seq_dir.join("mesh_depth").join(format!("{t}.png")), &mesh).unwrap();
    write_validity_png(seq_dir.join("validity_map").join(format!("{t}.png")), &validity).unwrap();
}

/// The five list lines of frame `i` of `seq`, relative to the root's parent as in their release.
fn entries(seq: &str, t: &str) -> [String; 5] {
    let f = |kind: &str| format!("void_parsed_line/data/{seq}/{kind}/{t}.png");
    [f("image"), f("mesh_depth"), f("validity_map"), f("ground_truth"), format!("void_parsed_line/data/{seq}/K.txt")]
}

fn write_lists(dir: &Path, split: &str, rows: &[[String; 5]]) {
    for (j, kind) in ["image", "mesh_depth", "validity_map", "ground_truth", "intrinsics"].iter().enumerate() {
        let text: String = rows.iter().map(|r| format!("{}\n", r[j])).collect();
        std::fs::write(dir.join(format!("{split}_{kind}.txt")), text).unwrap();
    }
}

/// The fake release under `root/void_parsed_line`; returns the file the bad train entry names.
///
/// - `living_room1`: 20 frames; the train list names frames 2..20 (0 and 1 are in the folder only,
///   as neighbours); frame 7's mesh depth entry names a file that is not there (removed).
/// - `mechanical_lab3`: 10 frames; the test list names frames 0, 2, 4, 6, 8 and an image that does
///   not exist.
fn fake_release(root: &Path) -> PathBuf {
    let dir = root.join("void_parsed_line");
    for (seq, n) in [(TRAIN_SEQ, N_TRAIN), (TEST_SEQ, N_TEST)] {
        let seq_dir = dir.join("data").join(seq);
        for i in 0..n {
            write_frame(&seq_dir, i);
        }
        // The full (uncropped) frame's K, as their K.txt holds it.
        std::fs::write(seq_dir.join("K.txt"), "50.0 0.0 48.0\n0.0 51.0 40.0\n0.0 0.0 1.0\n").unwrap();
    }
    let train: Vec<[String; 5]> = (2..N_TRAIN).map(|i| entries(TRAIN_SEQ, &ts(i))).collect();
    let missing = root.join(&train[5][1]); // frame 7's mesh depth
    std::fs::remove_file(&missing).unwrap();
    let mut test: Vec<[String; 5]> = (0..N_TEST).step_by(2).map(|i| entries(TEST_SEQ, &ts(i))).collect();
    test.push(entries(TEST_SEQ, "1552097999.0000"));
    write_lists(&dir, "train", &train);
    write_lists(&dir, "test", &test);
    missing
}

fn config(root: &Path, out: &Path) -> PrepareVoidAuthorsConfig {
    PrepareVoidAuthorsConfig {
        root: root.to_path_buf(),
        out: out.to_path_buf(),
        run: RunOptions { progress: false, ..RunOptions::default() },
        ..PrepareVoidAuthorsConfig::default()
    }
}

fn frame(seq: &str, i: usize) -> String {
    format!("{seq}/{}", ts(i))
}

#[test]
fn the_authors_processed_void_prepares_as_their_setup_reads_it() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let missing_mesh = fake_release(&root);
    let out = dir.path().join("prepared");
    let cfg = config(&root, &out);
    assert_eq!((cfg.cropped_margin, cfg.offset), (AUTHORS_CROPPED_MARGIN, 5));
    assert_eq!(AUTHORS_CROPPED_MARGIN, 16, "their VOID scripts pass --cropped_margin 16");
    let report = prepare_void_authors(&cfg).unwrap();
    let summary = report.summary();

    // Their training range: t in 5 .. n - 10 of the 20 frames, (t-5, t, t+5); t = 7 failed.
    let want: String = (5..N_TRAIN - 10)
        .filter(|&t| t != 7)
        .map(|t| format!("{} {} {}\n", frame(TRAIN_SEQ, t - 5), frame(TRAIN_SEQ, t), frame(TRAIN_SEQ, t + 5)))
        .collect();
    assert_eq!(std::fs::read_to_string(out.join("train_triplets.txt")).unwrap(), want);
    // The test sequence: (t, t, t) for every listed frame, the others unused.
    let want: String = (0..N_TEST).step_by(2).map(|t| format!("{}\n", frame(TEST_SEQ, t))).collect();
    assert_eq!(std::fs::read_to_string(out.join("test_frames.txt")).unwrap(), want);

    // The two bad entries fail their frame alone, each naming the missing file; the job goes on.
    assert_eq!(report.failed, 2, "{summary}");
    let f0 = &report.failures[0];
    assert_eq!((f0.sequence.as_str(), f0.timestamp.as_str()), (TRAIN_SEQ, ts(7).as_str()));
    assert_eq!(f0.file, missing_mesh);
    assert!(f0.message.contains(&missing_mesh.display().to_string()), "{}", f0.message);
    let f1 = &report.failures[1];
    let missing_image = root.join(format!("void_parsed_line/data/{TEST_SEQ}/image/1552097999.0000.png"));
    assert_eq!((f1.sequence.as_str(), f1.file.as_path()), (TEST_SEQ, missing_image.as_path()));
    // Listed: 18 train + 6 test frames; frames 0 and 1 of the train sequence are neighbours only.
    assert_eq!(report.prepared, 18 + 6 + 2 - 2, "{summary}");
    assert_eq!((report.train_frames, report.test_frames), (5, 5), "{summary}");
    assert_eq!((report.train_triplets, report.test_listed), (4, 5), "{summary}");
    assert_eq!(report.dataset, "void-authors");
    assert!(report.release_mesh, "training must take their mesh as given");
    assert_eq!(report.budget.max_features, None, "every feature their sketch was made from");
    assert_eq!(report.features.triangles, 0);
    // 4 points and 1 line a frame, over the 24 prepared frames.
    assert_eq!((report.features.points, report.features.lines), (4 * 24, 24), "{summary}");
    let manifest: PrepareReport = serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest, report);
    assert_eq!(manifest.config["cropped_margin"], 16);

    // K: the full frame's, shifted by the margin.
    let k = read_intrinsics(out.join(TRAIN_SEQ).join("K.txt")).unwrap();
    assert_eq!((k.fx, k.fy, k.cx, k.cy), (50.0, 51.0, 48.0 - 16.0, 40.0 - 16.0));

    // Their maps as given: mesh depth and validity map byte for byte; the frames are not cropped.
    let src = root.join("void_parsed_line/data").join(TRAIN_SEQ);
    let t = ts(5);
    for kind in ["mesh_depth", "validity_map", "image", "ground_truth"] {
        let (a, b) = (src.join(kind).join(format!("{t}.png")), out.join(TRAIN_SEQ).join(kind).join(format!("{t}.png")));
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "{kind}");
    }
    let mesh = read_depth_png(src.join("mesh_depth").join(format!("{t}.png"))).unwrap();
    assert_eq!((mesh.width, mesh.height), (W, H));
    assert!(!out.join(TRAIN_SEQ).join("mesh_uv").join(format!("{t}.csv")).exists(), "no triangles to write");

    // The features JSON: their validity pixels with the mesh depth there, a drawn row run as a line.
    let ff = read_features_json(out.join(TRAIN_SEQ).join("features").join(format!("{t}.json"))).unwrap();
    assert_eq!((ff.width, ff.height), (W, H));
    assert_eq!(ff.intrinsics, k);
    let mut got: Vec<(u32, u32)> = ff.points.iter().map(|p| (p.x as u32, p.y as u32)).collect();
    got.sort_by_key(|&(x, y)| (y, x));
    let mut want = POINTS.to_vec();
    want.sort_by_key(|&(x, y)| (y, x));
    assert_eq!(got, want);
    for p in &ff.points {
        assert_eq!(p.z as f32, mesh.get(p.x as u32, p.y as u32));
    }
    assert_eq!(ff.lines.len(), 1);
    let (a, b) = (ff.lines[0].start(), ff.lines[0].end());
    let ends = [(a.x, a.y), (b.x, b.y)];
    let (x0, x1) = (f64::from(*LINE_X.start()), f64::from(*LINE_X.end()));
    let y = f64::from(LINE_ROW);
    assert!(ends == [(x0, y), (x1, y)] || ends == [(x1, y), (x0, y)], "{ends:?}");
    assert_eq!(a.z as f32, mesh.get(a.x as u32, LINE_ROW));
    // The prepared sparse depth is their mesh depth at their validity pixels.
    let sparse = read_depth_png(out.join(TRAIN_SEQ).join("sparse_depth").join(format!("{t}.png"))).unwrap();
    assert_eq!(sparse.data.iter().filter(|&&z| z > 0.0).count(), POINTS.len() + LINE_X.count());
    assert_eq!(sparse.get(20, LINE_ROW), mesh.get(20, LINE_ROW));

    // A second run skips every prepared frame and gives the same lists.
    let again = prepare_void_authors(&cfg).unwrap();
    assert_eq!((again.prepared, again.skipped, again.failed), (0, 24, 2));
    assert_eq!(again.train_triplets, 4);
}

#[test]
fn the_margin_and_the_offset_are_options() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    fake_release(&root);
    let out = dir.path().join("prepared");
    let cfg = PrepareVoidAuthorsConfig { cropped_margin: 4, offset: 3, ..config(&root, &out) };
    let report = prepare_void_authors(&cfg).unwrap();
    let k = read_intrinsics(out.join(TEST_SEQ).join("K.txt")).unwrap();
    assert_eq!((k.cx, k.cy), (44.0, 36.0));
    // range(3, 20 - 6): t = 3 .. 13, (t-3, t, t+3); t = 7 and the triplets naming it (t = 4, 10) fail.
    let want: Vec<String> = (3..N_TRAIN - 6)
        .filter(|&t| ![4, 7, 10].contains(&t))
        .map(|t| format!("{} {} {}", frame(TRAIN_SEQ, t - 3), frame(TRAIN_SEQ, t), frame(TRAIN_SEQ, t + 3)))
        .collect();
    let got: Vec<String> = std::fs::read_to_string(out.join("train_triplets.txt")).unwrap().lines().map(str::to_string).collect();
    assert_eq!(got, want, "{}", report.summary());
}

#[test]
fn a_missing_release_folder_or_list_stops_the_run_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("prepared");
    let root = dir.path().join("data");
    std::fs::create_dir_all(&root).unwrap();
    let e = prepare_void_authors(&config(&root, &out)).unwrap_err().to_string();
    assert!(e.contains("no void_parsed_line/ folder"), "{e}");
    fake_release(&root);
    std::fs::remove_file(root.join("void_parsed_line/test_ground_truth.txt")).unwrap();
    let e = prepare_void_authors(&config(&root, &out)).unwrap_err().to_string();
    assert!(e.contains("test_ground_truth.txt"), "{e}");
    assert!(!out.join("manifest.json").exists());
}
