//! Checks an imported pose network against the authors' code once, at paper size (its checkpoint,
//! 16 MB, is too large to commit): `cargo run --release -p structmdc-models --example pose_parity --
//! POSE.pth DIR`, where DIR holds `image.png`, `image_prev.png`, `image_next.png` and the authors'
//! eval-mode poses `pose01_eval.npy` (image, image_prev) and `pose02_eval.npy` (image, image_next),
//! made with `make_fixtures.py --size paper` (fixtures/official-small) and their `PoseNetModel`.

use std::path::{Path, PathBuf};

use structmdc_models::import_pose;
use tch::{Device, Tensor};

fn image(dir: &Path, name: &str) -> Tensor {
    let img = structmdc_features::read_rgb(dir.join(name)).expect("image");
    let (w, h) = img.dimensions();
    let chw: Vec<f32> = (0..3).flat_map(|c| img.pixels().map(move |p| p.0[c] as f32 / 255.0)).collect();
    Tensor::from_slice(&chw).view([1, 3, h as i64, w as i64])
}

fn main() {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [pose_pth, dir] = args.as_slice() else {
        eprintln!("usage: pose_parity POSE.pth DIR");
        std::process::exit(2);
    };
    tch::set_num_threads(2);
    let imported = import_pose(pose_pth, Device::Cpu).unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "pose net: {} tensors, ours {} parameters, the authors' {}; skipped {}",
        imported.report.tensors_loaded,
        imported.report.parameters_ours,
        imported.report.parameters_authors,
        imported.report.skipped.len()
    );
    let i0 = image(dir, "image.png");
    for (other, want) in [("image_prev.png", "pose01_eval.npy"), ("image_next.png", "pose02_eval.npy")] {
        let got = tch::no_grad(|| imported.net.forward_t(&i0, &image(dir, other), false));
        let want = structmdc_pth::npy::read_npy_f32(dir.join(want)).expect("npy");
        let want = Tensor::from_slice(&want.data).view([1, 4, 4]);
        let d = (&got - &want).abs().max().double_value(&[]);
        println!("pose(image, {other}): max |difference| of the 4x4 pose {d:.3e}");
    }
}
