//! How the `structmdc` binary ends on a user's error, and what it says about features it leaves
//! out, through the real binary (inputs built as in `complete.rs`).
//!
//! An error ends with `error: <message>` and its `caused by:` chain and exit code 1, never a
//! backtrace, even with `RUST_BACKTRACE=1` set (common on developers' machines): a backtrace is for
//! bugs (panics) and only hides a user's message. A feature left out (a depth of 1e308 m) is said on
//! stderr, and the run still succeeds.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use structmdc_features::{
    write_features_json, write_intrinsics, write_rgb, FrameFeatures, Intrinsics, LineFeature, PointFeature, RgbImage,
};
use structmdc_models::{save_checkpoint, DepthCompletionModel, ModelConfig, Variant};
use tch::{nn::VarStore, Device};

const W: u32 = 64;
const H: u32 = 48;

/// A frame (image, `K.txt`, features of a slanted plane) and a P+L+M+R checkpoint in a temporary folder.
struct Frame {
    dir: tempfile::TempDir,
}

impl Frame {
    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
}

fn k() -> Intrinsics {
    Intrinsics::VOID.scaled(W as f64 / 640.0, H as f64 / 480.0)
}

fn features() -> FrameFeatures {
    let z = |x: f64, y: f64| 1.0 / (0.3 + 0.004 * x + 0.002 * y);
    let p = |x: f64, y: f64| PointFeature::new(x, y, z(x, y));
    let mut ff = FrameFeatures::new(W, H, k());
    ff.points = vec![p(0.0, 0.0), p(63.0, 0.0), p(0.0, 47.0), p(63.0, 47.0), p(30.0, 20.0)];
    ff.lines = vec![LineFeature::new(p(5.0, 30.0), p(55.0, 35.0))];
    ff
}

fn frame() -> Frame {
    let dir = tempfile::tempdir().unwrap();
    let f = Frame { dir };
    let img = RgbImage::from_fn(W, H, |x, y| image::Rgb([(x * 4) as u8, (y * 5) as u8, ((x ^ y) * 8) as u8]));
    write_rgb(f.path("frame.png"), &img).unwrap();
    write_intrinsics(f.path("K.txt"), &k()).unwrap();
    write_features_json(f.path("frame.json"), &features()).unwrap();
    let cfg = ModelConfig::tiny(Variant::PLMR);
    let vs = VarStore::new(Device::Cpu);
    let _model = DepthCompletionModel::new(&vs.root(), &cfg);
    save_checkpoint(&f.path("ckpt"), &vs, &cfg).unwrap();
    f
}

/// Runs the binary with `RUST_BACKTRACE=1`, as on a developer's machine (and without a
/// RUST_LIB_BACKTRACE of the environment the tests run in, which would decide instead).
fn structmdc(f: &Frame, args: &[&str], paths: &[(&str, PathBuf)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_structmdc"));
    cmd.args(args);
    for (flag, p) in paths {
        cmd.arg(flag).arg(p);
    }
    cmd.env("RUST_BACKTRACE", "1").env_remove("RUST_LIB_BACKTRACE").current_dir(f.dir.path());
    cmd.output().unwrap()
}

fn complete(f: &Frame, image: &Path, intrinsics: &Path, checkpoint: &Path, features: &Path) -> Output {
    let paths = [("--image", image), ("--features", features), ("--intrinsics", intrinsics), ("--checkpoint", checkpoint)];
    let mut paths: Vec<(&str, PathBuf)> = paths.iter().map(|(flag, p)| (*flag, p.to_path_buf())).collect();
    paths.push(("--out", f.path("out/depth.png")));
    structmdc(f, &["complete"], &paths)
}

/// A user's error: exit code 1, `error: ` with every needle, and no backtrace or panic.
fn user_error(out: &Output, needles: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "expected exit code 1; stderr:\n{stderr}");
    assert!(stderr.contains("error: "), "no `error: ` line:\n{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "stderr lacks {n:?}:\n{stderr}");
    }
    let lower = stderr.to_lowercase();
    for bad in ["stack backtrace", "backtrace:", "panicked"] {
        assert!(!lower.contains(bad), "stderr holds {bad:?}:\n{stderr}");
    }
    stderr
}

#[test]
fn a_truncated_png_ends_with_its_message_and_no_backtrace() {
    let f = frame();
    let bytes = std::fs::read(f.path("frame.png")).unwrap();
    std::fs::write(f.path("truncated.png"), &bytes[..bytes.len() / 2]).unwrap();
    let (truncated, feats) = (f.path("truncated.png"), f.path("frame.json"));
    // sketch: the error and its cause chain.
    let sketch = [("--image", truncated.clone()), ("--features", feats.clone()), ("--out", f.path("sketch"))];
    let stderr = user_error(&structmdc(&f, &["sketch"], &sketch), &["truncated.png"]);
    assert!(stderr.contains("caused by: "), "the cause chain is printed:\n{stderr}");
    // complete: the frame's failure, then the run's error.
    user_error(
        &complete(&f, &truncated, &f.path("K.txt"), &f.path("ckpt"), &feats),
        &["complete: FAILED", "truncated.png", "error: 1 of 1 frame(s) failed"],
    );
}

#[test]
fn a_nan_in_k_ends_with_its_message_and_no_backtrace() {
    let f = frame();
    std::fs::write(f.path("K_nan.txt"), "NaN 0 32\n0 52 24\n0 0 1\n").unwrap();
    user_error(&complete(&f, &f.path("frame.png"), &f.path("K_nan.txt"), &f.path("ckpt"), &f.path("frame.json")), &["K_nan.txt", "NaN"]);
}

#[test]
fn a_checkpoint_folder_without_weights_ends_with_its_message_and_no_backtrace() {
    let f = frame();
    let empty = f.path("ckpt-config-only");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::copy(f.path("ckpt/config.json"), empty.join("config.json")).unwrap();
    user_error(&complete(&f, &f.path("frame.png"), &f.path("K.txt"), &empty, &f.path("frame.json")), &["ckpt-config-only"]);
}

#[test]
fn a_feature_at_1e308_m_is_reported_dropped_and_the_run_succeeds() {
    let f = frame();
    let mut ff = features();
    ff.points.push(PointFeature::new(40.0, 10.0, 1e308));
    write_features_json(f.path("far.json"), &ff).unwrap();
    let said = "1 feature dropped: depth out of range, not in [1e-6, 1e6] m (1 point)";

    let sketch =
        structmdc(&f, &["sketch"], &[("--image", f.path("frame.png")), ("--features", f.path("far.json")), ("--out", f.path("sketch"))]);
    let stderr = String::from_utf8_lossy(&sketch.stderr);
    assert!(sketch.status.success(), "{stderr}");
    assert!(stderr.contains(&format!("sketch: {said}")), "{stderr}");

    let run = complete(&f, &f.path("frame.png"), &f.path("K.txt"), &f.path("ckpt"), &f.path("far.json"));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains(&format!("frame.png: {said}")), "{stderr}");
    assert!(f.path("out/depth.png").is_file());

    // Nothing dropped, nothing said.
    let clean = complete(&f, &f.path("frame.png"), &f.path("K.txt"), &f.path("ckpt"), &f.path("frame.json"));
    assert!(clean.status.success());
    assert!(!String::from_utf8_lossy(&clean.stderr).contains("dropped"));
}
