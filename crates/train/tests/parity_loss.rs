//! The four loss terms equal the authors' `compute_loss` on the same inputs
//! (`fixtures/official-small/manifest.json`, made with their code).

use std::path::{Path, PathBuf};

use structmdc_features::{read_depth_png, read_intrinsics, read_rgb};
use structmdc_infer::{image_chw, Crop};
use structmdc_losses::{total_loss, LossConfig, LossInputs, LossWeights, Neighbour, SsimBorder};
use tch::Tensor;

fn official(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/official-small").join(name)
}

fn image(name: &str) -> Tensor {
    let img = read_rgb(official(name)).unwrap();
    let (w, h) = img.dimensions();
    let mut chw = Vec::new();
    image_chw(&img, &Crop { left: 0, top: 0, width: w, height: h }, &mut chw);
    Tensor::from_slice(&chw).view([1, 3, h as i64, w as i64])
}

fn depth_png(name: &str) -> Tensor {
    let d = read_depth_png(official(name)).unwrap();
    Tensor::from_slice(&d.data).view([1, 1, d.height as i64, d.width as i64])
}

fn npy(name: &str) -> Tensor {
    let a = structmdc_pth::npy::read_npy_f32(official(name)).unwrap();
    let shape: Vec<i64> = a.shape.iter().map(|&d| d as i64).collect();
    Tensor::from_slice(&a.data).view(shape.as_slice())
}

/// Our terms for the fixture's inputs with `border`: (colour, structure, sparse, smoothness, total).
fn our_terms(border: SsimBorder) -> [f64; 5] {
    tch::set_num_threads(1);
    let (image0, image1, image2) = (image("image.png"), image("image_prev.png"), image("image_next.png"));
    let depth = npy("structmdc_output_depth.npy").view([1, 1, 64, 96]);
    let validity = depth_png("validity_map.png");
    let sparse = depth_png("mesh_depth.png") * &validity;
    let k = read_intrinsics(official("K.txt")).unwrap();
    let k = Tensor::from_slice(&[k.fx as f32, 0.0, k.cx as f32, 0.0, k.fy as f32, k.cy as f32, 0.0, 0.0, 1.0]).view([1, 3, 3]);
    let (pose01, pose02) = (npy("pose01.npy").view([1, 4, 4]), npy("pose02.npy").view([1, 4, 4]));
    let neighbours =
        [Neighbour { image: &image1, pose_target_to_source: &pose01 }, Neighbour { image: &image2, pose_target_to_source: &pose02 }];
    let inputs = LossInputs {
        image: &image0,
        depth: &depth,
        sparse_depth: &sparse,
        validity: Some(&validity),
        intrinsics: &k,
        neighbours: &neighbours,
    };
    // The fixture's weights; compute_loss itself removes no outliers (kernel 1 disables it).
    let config = LossConfig {
        weights: LossWeights { w_p: 1.0, w_s: 0.6, w_l: 0.04, w_1: 0.15, w_2: 0.95 },
        outlier_kernel_size: 1,
        ssim_border: border,
        ..LossConfig::paper()
    };
    let t = total_loss(&inputs, &config).unwrap().to_host().unwrap();
    [t.color, t.structure, t.sparse, t.smoothness, t.total]
}

fn authors_terms() -> [f64; 5] {
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(official("manifest.json")).unwrap()).unwrap();
    let t = &m["outputs"]["structmdc"]["loss_terms"];
    ["loss_color", "loss_structure", "loss_sparse_depth", "loss_smoothness", "loss"].map(|k| t[k].as_f64().unwrap())
}

#[test]
fn loss_terms_equal_the_authors_compute_loss() {
    let ours = our_terms(SsimBorder::Valid);
    let theirs = authors_terms();
    for (name, (a, b)) in ["colour", "structure", "sparse depth", "smoothness", "total"].iter().zip(ours.iter().zip(theirs.iter())) {
        let rel = (a - b).abs() / b.abs();
        eprintln!("{name}: ours {a:.7} theirs {b:.7} relative difference {rel:.2e}");
        assert!(rel <= 1e-4, "{name}: ours {a} theirs {b} (relative {rel:.2e})");
    }
}

#[test]
fn the_reflect_border_is_a_different_loss() {
    // The switch is real: the Monodepth2-style border moves the structure term by about 1%.
    let reflect = our_terms(SsimBorder::Reflect)[1];
    let theirs = authors_terms()[1];
    assert!((reflect - theirs).abs() / theirs > 1e-3, "reflect {reflect} vs theirs {theirs}");
}
