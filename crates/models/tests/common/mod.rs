#![allow(dead_code)]
use structmdc_models::Variant;
use tch::{Device, Kind, Tensor};

/// libtorch intra-op threads for tests: the machine is shared.
pub fn init() {
    tch::set_num_threads(2);
}

/// Deterministic inputs of the right kind for `variant` (batch `b`, size h x w).
pub fn inputs(variant: Variant, b: i64, h: i64, w: i64, seed: i64) -> (Tensor, Tensor, Tensor, Tensor) {
    let _seeded = structmdc_models::seed_generator(seed);
    let opts = (Kind::Float, Device::Cpu);
    let image = Tensor::rand([b, 3, h, w], opts);
    let values = Tensor::rand([b, 1, h, w], opts) * 4.0 + 0.5;
    let validity = if variant.uses_mesh_depth() {
        // A filled "hull" with a zero border, like mesh depth.
        let m = Tensor::zeros([b, 1, h, w], opts);
        let _ = m.narrow(2, h / 6, h - 2 * (h / 6)).narrow(3, w / 6, w - 2 * (w / 6)).fill_(1.0);
        m
    } else {
        Tensor::rand([b, 1, h, w], opts).lt(0.02).to_kind(Kind::Float)
    };
    let depth = values * &validity;
    let k = Tensor::from_slice(&[
        514.638f32 * w as f32 / 640.0,
        0.0,
        w as f32 / 2.0,
        0.0,
        518.858 * h as f32 / 480.0,
        h as f32 / 2.0,
        0.0,
        0.0,
        1.0,
    ])
    .view([1, 3, 3])
    .repeat([b, 1, 1]);
    (image, depth, validity, k)
}

pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

/// The parity fixtures made with the authors' code (`fixtures/official-small/README.md`).
pub fn official(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/official-small").join(name)
}

/// A float32 `.npy` file: (shape, values).
pub fn read_npy_f32(path: &std::path::Path) -> (Vec<i64>, Vec<f32>) {
    let a = structmdc_pth::npy::read_npy_f32(path).unwrap();
    (a.shape.iter().map(|&d| d as i64).collect(), a.data)
}

/// The fixture frame as network inputs: image [1,3,H,W] in [0,1], mesh depth, sparse depth,
/// validity [1,1,H,W] and K [1,3,3].
pub struct OfficialFrame {
    pub image: Tensor,
    pub image_prev: Tensor,
    pub image_next: Tensor,
    pub mesh_depth: Tensor,
    pub sparse_depth: Tensor,
    pub validity: Tensor,
    pub k: Tensor,
}

pub fn official_frame() -> OfficialFrame {
    use structmdc_features::{read_depth_png, read_intrinsics, read_rgb};
    let rgb = |name: &str| {
        let img = read_rgb(official(name)).unwrap();
        let (w, h) = img.dimensions();
        let chw: Vec<f32> = (0..3).flat_map(|c| img.pixels().map(move |p| p.0[c] as f32 / 255.0)).collect();
        Tensor::from_slice(&chw).view([1, 3, h as i64, w as i64])
    };
    let depth = |name: &str| {
        let d = read_depth_png(official(name)).unwrap();
        Tensor::from_slice(&d.data).view([1, 1, d.height as i64, d.width as i64])
    };
    let k = read_intrinsics(official("K.txt")).unwrap();
    let k = Tensor::from_slice(&[k.fx as f32, 0.0, k.cx as f32, 0.0, k.fy as f32, k.cy as f32, 0.0, 0.0, 1.0]).view([1, 3, 3]);
    OfficialFrame {
        image: rgb("image.png"),
        image_prev: rgb("image_prev.png"),
        image_next: rgb("image_next.png"),
        mesh_depth: depth("mesh_depth.png"),
        sparse_depth: depth("sparse_depth.png"),
        validity: depth("validity_map.png"),
        k,
    }
}
