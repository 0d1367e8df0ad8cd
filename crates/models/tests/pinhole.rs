//! K^-1 without a synchronising inverse, and the encoder's constants built on the device: the
//! closed form of `pinhole_inverse` against libtorch's `inverse` on random pinhole intrinsics in
//! float64, and `scale_intrinsics` against the host-array scale it replaces, bit for bit.

mod common;

use structmdc_models::{camera_coordinates, pinhole_inverse, scale_intrinsics, seed_generator};
use tch::{Device, Kind, Tensor};

const N: i64 = 2000;

/// `N` random pinhole matrices [fx s cx; 0 fy cy; 0 0 1] of `kind`: focal lengths 50 to 2000 px,
/// skew within +-5 px, principal points anywhere in a 1280 x 720 image.
fn random_pinhole(kind: Kind) -> Tensor {
    let opts = (kind, Device::Cpu);
    let _seeded = seed_generator(26);
    let uniform = |lo: f64, hi: f64| Tensor::rand([N], opts) * (hi - lo) + lo;
    let (fx, fy, s, cx, cy) = (uniform(50.0, 2000.0), uniform(50.0, 2000.0), uniform(-5.0, 5.0), uniform(0.0, 1280.0), uniform(0.0, 720.0));
    let (zero, one) = (Tensor::zeros([N], opts), Tensor::ones([N], opts));
    Tensor::stack(&[fx, s, cx, zero.shallow_clone(), fy, cy, zero.shallow_clone(), zero, one], 1).view([N, 3, 3])
}

fn max(t: &Tensor) -> f64 {
    t.max().double_value(&[])
}

#[test]
fn the_closed_form_inverse_equals_libtorchs_inverse_to_rounding() {
    common::init();
    let k = random_pinhole(Kind::Double);
    let closed = pinhole_inverse(&k);
    let lu = k.inverse();
    // An inverse computed in floating point is within c n u |K^-1| |K| |K^-1| of the true one,
    // entry by entry (Higham, Accuracy and Stability of Numerical Algorithms, §14.3; n = 3, u the
    // unit roundoff); c = 2: each method within n u of it. The bound is 0 where K^-1 has its
    // exact zeros and 1, so those must be exact.
    let scale = lu.abs().matmul(&k.abs()).matmul(&lu.abs());
    let u = f64::EPSILON / 2.0;
    let err = (&closed - &lu).abs();
    let ratio = max(&(&err / (&scale * u).clamp_min(f64::MIN_POSITIVE)));
    eprintln!("closed form vs inverse(): max |difference| {:.2e}, at most {ratio:.2} u |K^-1||K||K^-1|", max(&err));
    assert!(ratio <= 2.0 * 3.0, "difference {ratio} u |K^-1||K||K^-1|");
    // The entries are at most a few in magnitude (|cx / fx| up to ~26): a few 1e-15 at most.
    assert!(max(&err) < 1e-13, "{}", max(&err));
}

#[test]
fn camera_coordinates_are_k_inverse_times_the_pixel_grid() {
    common::init();
    let k = random_pinhole(Kind::Double).narrow(0, 0, 8);
    let (h, w) = (5, 7);
    let c = camera_coordinates(&k, (h, w));
    assert_eq!(c.size(), [8, 3, h, w]);
    let opts = (Kind::Double, Device::Cpu);
    let xs = Tensor::arange(w, opts).view([1, w]).expand([h, w], false);
    let ys = Tensor::arange(h, opts).view([h, 1]).expand([h, w], false);
    let xy1 = Tensor::stack(&[xs, ys, Tensor::ones([h, w], opts)], 0).view([1, 3, h * w]);
    let want = k.inverse().matmul(&xy1).view([8, 3, h, w]);
    // Entries up to ~|cx / fx| + w / fx: rounding of a few units in 1e-16.
    assert!(max(&(&c - &want).abs()) < 1e-14);
}

#[test]
fn scaled_intrinsics_equal_the_host_array_scale_bit_for_bit() {
    common::init();
    let k = random_pinhole(Kind::Float).narrow(0, 0, 16);
    for (full, level) in [((480, 640), (240, 320)), ((60, 81), (30, 41)), ((448, 608), (56, 76)), ((7, 9), (4, 5))] {
        let sx = level.1 as f64 / full.1 as f64;
        let sy = level.0 as f64 / full.0 as f64;
        // The scale as it was built before: a host array, copied to K's device every forward.
        let host = Tensor::from_slice(&[sx, 1.0, sx, 1.0, sy, sy, 1.0, 1.0, 1.0]).to_kind(k.kind()).view([1, 3, 3]);
        assert!(scale_intrinsics(&k, full, level).equal(&(&k * host)), "{full:?} -> {level:?}");
    }
}
