//! Outputs never overwrite inputs, honest resumes (stamps match configuration and inputs; a stale
//! stamp goes before a frame is rewritten), bad names and list entries fail their frame alone.

mod common;

use std::path::{Path, PathBuf};

use structmdc_features::{FeaturesError, VoidDataset};
use structmdc_prepare::{prepare_plad, prepare_void, FillMode, PrepareError, PreparePladConfig, RunOptions};

/// Every file under `dir` with its length and modification time.
fn snapshot(dir: &Path) -> Vec<(PathBuf, u64, std::time::SystemTime)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            if m.is_dir() {
                stack.push(p);
            } else {
                v.push((p, m.len(), m.modified().unwrap()));
            }
        }
    }
    v.sort();
    v
}

#[test]
fn an_output_over_the_release_is_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 3, 64, 48);
    let before = snapshot(dir.path());
    let root = synth.root.clone();
    for (out, inside) in [
        (root.join("void_150/data"), true),
        (root.clone(), false),
        (dir.path().to_path_buf(), false),
        (root.join("void_150/../void_150/data/synth_000/new"), true),
    ] {
        let cfg = common::void_cfg(&root, &out, 1);
        let e = prepare_void(&cfg).unwrap_err();
        assert!(matches!(e, PrepareError::Features(FeaturesError::OutputOverInput(_))), "{}: {e}", out.display());
        let msg = e.to_string();
        assert!(msg.contains("data set root") && msg.contains(&out.display().to_string()), "{msg}");
        if inside {
            assert!(msg.contains("lies inside the input data set root"), "{msg}");
        }
    }
    let plad = PreparePladConfig {
        root: root.clone(),
        out: root.join("seq/prepared"),
        run: RunOptions { progress: false, ..RunOptions::default() },
        ..PreparePladConfig::default()
    };
    assert!(matches!(prepare_plad(&plad), Err(PrepareError::Features(FeaturesError::OutputOverInput(_)))));
    assert_eq!(snapshot(dir.path()), before, "nothing was written");
}

#[test]
fn a_changed_input_makes_its_frame_stale() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 4, 64, 48);
    let out = dir.path().join("prepared");
    let cfg = common::void_cfg(&synth.root, &out, 1);
    assert_eq!(prepare_void(&cfg).unwrap().prepared, 4);
    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    // New ground truth for frame 2 (same size, other content, later modification time).
    let gt = &ds.train[2].ground_truth;
    let mut d = structmdc_features::read_depth_png(gt).unwrap();
    d.data.iter_mut().for_each(|z| *z *= 1.5);
    structmdc_features::write_depth_png(gt, &d).unwrap();
    let f = std::fs::File::options().write(true).open(gt).unwrap();
    f.set_modified(std::time::SystemTime::now() + std::time::Duration::from_secs(5)).unwrap();
    let again = prepare_void(&cfg).unwrap();
    assert_eq!((again.prepared, again.skipped, again.failed), (1, 3, 0), "{}", again.summary());
}

/// A re-preparation under another configuration that stops half-way through a frame must not
/// leave the old stamp claiming the old configuration over the new outputs.
#[test]
fn a_stale_stamp_is_removed_before_the_frame_is_rewritten() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 3, 64, 48);
    let out = dir.path().join("prepared");
    let a = common::void_cfg(&synth.root, &out, 1);
    assert_eq!(prepare_void(&a).unwrap().prepared, 3);
    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    let s = &ds.train[1];
    let outputs = common::frame_outputs(&out, &s.sequence, &s.timestamp);
    let uv = outputs.iter().find(|p| p.to_string_lossy().contains("mesh_uv")).unwrap().clone();
    let uv_a = std::fs::read(&uv).unwrap();
    // Configuration B fails at the frame's last output (a folder in the way): the earlier
    // outputs already hold B.
    std::fs::remove_file(&uv).unwrap();
    std::fs::create_dir_all(uv.join("blocker")).unwrap();
    let mut b = a.clone();
    b.mode = FillMode::ImageLinear;
    let rb = prepare_void(&b).unwrap();
    assert_eq!(rb.failed, 1, "{}", rb.summary());
    // Put A's last output back: every output exists again, but the frame now holds B's mesh depth.
    std::fs::remove_dir_all(&uv).unwrap();
    std::fs::write(&uv, uv_a).unwrap();
    let stamp = out.join(&s.sequence).join(".done").join(format!("{}.json", s.timestamp));
    assert!(!stamp.exists(), "the stale stamp was removed before rewriting");
    let ra = prepare_void(&a).unwrap();
    assert_eq!((ra.prepared, ra.failed), (3, 0), "{}", ra.summary());
}

#[test]
fn sequence_names_the_layout_cannot_hold_fail_their_frames_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 3, 64, 48);
    let d150 = synth.root.join("void_150");
    // Rename the sequence to one with a space, and another copy to one with a leading '#'.
    std::fs::rename(d150.join("data/synth_000"), d150.join("data/synth 000")).unwrap();
    for e in std::fs::read_dir(&d150).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "txt") {
            let t = std::fs::read_to_string(&p).unwrap().replace("synth_000", "synth 000");
            std::fs::write(&p, t).unwrap();
        }
    }
    let out = dir.path().join("prepared");
    let r = prepare_void(&common::void_cfg(&synth.root, &out, 1)).unwrap();
    assert_eq!((r.prepared, r.failed), (0, 3), "{}", r.summary());
    assert!(r.failures.iter().all(|f| f.sequence == "synth 000"));
    let m = &r.failures[0].message;
    assert!(m.contains("\"synth 000\"") && m.contains("whitespace"), "{m}");
    assert_eq!(std::fs::read_to_string(out.join("test_frames.txt")).unwrap(), "");

    std::fs::rename(d150.join("data/synth 000"), d150.join("data/#synth")).unwrap();
    for e in std::fs::read_dir(&d150).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "txt") {
            let t = std::fs::read_to_string(&p).unwrap().replace("synth 000", "#synth");
            std::fs::write(&p, t).unwrap();
        }
    }
    let r = prepare_void(&common::void_cfg(&synth.root, &out, 1)).unwrap();
    assert_eq!((r.prepared, r.failed), (0, 3), "{}", r.summary());
    assert!(r.failures[0].message.contains("'#'"), "{}", r.failures[0].message);
}

#[test]
fn a_list_entry_outside_the_root_fails_its_frame_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 4, 64, 48);
    let list = synth.root.join("void_150/train_ground_truth.txt");
    let text = std::fs::read_to_string(&list).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[1] = format!("void_150/../../{}", lines[1]);
    std::fs::write(&list, lines.join("\n") + "\n").unwrap();
    let out = dir.path().join("prepared");
    let r = prepare_void(&common::void_cfg(&synth.root, &out, 1)).unwrap();
    // 4 frames in train and test (one sequence): one fails from the train list, and the test
    // list's copy of the same frame is prepared.
    assert_eq!(r.failed, 1, "{}", r.summary());
    assert!(r.prepared >= 3, "{}", r.summary());
    let f = &r.failures[0];
    assert!(f.file.ends_with("train_ground_truth.txt"), "{f:?}");
    assert!(f.message.contains("outside the data set root"), "{}", f.message);
}

#[cfg(unix)]
#[test]
fn symlinked_inputs_are_carried_as_their_targets() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 3, 64, 48);
    let ds = VoidDataset::open(&synth.root, 150).unwrap();
    // Replace an image by a relative symlink to a copy elsewhere in the release.
    let img = &ds.train[0].image;
    let stash = synth.root.join("void_150/stash.png");
    std::fs::rename(img, &stash).unwrap();
    std::os::unix::fs::symlink("../../../stash.png", img).unwrap();
    assert!(img.is_file());
    let out = dir.path().join("prepared");
    let r = prepare_void(&common::void_cfg(&synth.root, &out, 1)).unwrap();
    assert_eq!(r.failed, 0, "{}", r.summary());
    let dst = out.join(&ds.train[0].sequence).join("image").join(format!("{}.png", ds.train[0].timestamp));
    assert!(std::fs::symlink_metadata(&dst).unwrap().file_type().is_file());
    assert_eq!(std::fs::read(&dst).unwrap(), std::fs::read(&stash).unwrap());
}

/// Invalid numbers anywhere in a preparation configuration stop the run up front, naming the field.
#[test]
fn invalid_configurations_are_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let synth = common::synth(dir.path(), 1, 3, 64, 48);
    let out = dir.path().join("prepared");
    let mut cfg = common::void_cfg(&synth.root, &out, 1);
    cfg.mesh.merge_distance = f64::NAN;
    let e = prepare_void(&cfg).unwrap_err();
    assert!(matches!(&e, PrepareError::Config(m) if m.contains("merge_distance")), "{e}");
    let mut cfg = common::void_cfg(&synth.root, &out, 1);
    cfg.mesh.max_depth = f64::INFINITY;
    assert!(prepare_void(&cfg).unwrap_err().to_string().contains("max_depth"));
    let mut cfg = common::void_cfg(&synth.root, &out, 1);
    cfg.detect.sampling.max_depth_m = Some(f64::INFINITY);
    assert!(prepare_void(&cfg).unwrap_err().to_string().contains("max_depth_m"));
    let mut cfg = common::void_cfg(&synth.root, &out, 1);
    cfg.image_size = Some([0, 48]);
    assert!(prepare_void(&cfg).unwrap_err().to_string().contains("image_size"));
    assert!(!out.exists(), "nothing written");
    // On load: a negative mesh value in the JSON configuration is refused by name.
    let e = serde_json::from_str::<structmdc_prepare::PrepareVoidConfig>(r#"{"mesh": {"merge_distance": -1}}"#).unwrap_err();
    assert!(e.to_string().contains("merge_distance"), "{e}");
}
