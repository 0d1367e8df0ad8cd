//! Known-geometry tests of the unsupervised losses: exact answers on small images.

use structmdc_losses::*;
use tch::{nn, nn::OptimizerConfig, Device, Kind, Tensor};

const F: (Kind, Device) = (Kind::Float, Device::Cpu);

/// One intra-op thread: these tensors are tiny, and on a shared, loaded machine libtorch's
/// thread pool made the learning test 20x slower (2.6 s vs 50 s measured with 2 threads).
fn one_thread() {
    tch::set_num_threads(1);
}

fn values(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).flatten(0, -1)).unwrap()
}

fn scalar(t: &Tensor) -> f64 {
    t.double_value(&[])
}

fn intrinsics(b: i64, fx: f64, fy: f64, cx: f64, cy: f64) -> Tensor {
    let k = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0].map(|v| v as f32);
    Tensor::from_slice(&k).view([1, 3, 3]).repeat([b, 1, 1])
}

fn translation(b: i64, tx: f64, ty: f64, tz: f64) -> Tensor {
    let mut m = [0f32; 16];
    for i in 0..4 {
        m[i * 4 + i] = 1.0;
    }
    m[3] = tx as f32;
    m[7] = ty as f32;
    m[11] = tz as f32;
    Tensor::from_slice(&m).view([1, 4, 4]).repeat([b, 1, 1])
}

/// Deterministic pseudo-random numbers in [0, 1) (a 64-bit LCG), so tests need no RNG crate.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A tensor of `shape` with values uniform in [lo, hi) from [`Lcg`] `seed`: the same values in every
/// run, whatever the other tests of this binary draw from libtorch's one process-wide generator
/// concurrently (a `tch::manual_seed` + `Tensor::rand` here would interleave with their draws).
fn uniform(shape: &[i64], lo: f64, hi: f64, seed: u64) -> Tensor {
    let mut rng = Lcg(seed);
    let n: i64 = shape.iter().product();
    let data: Vec<f32> = (0..n).map(|_| (lo + (hi - lo) * rng.next()) as f32).collect();
    Tensor::from_slice(&data).view(shape)
}

/// A smooth random image `[b, 3, h, w]` in [0.1, 0.9]: a few low-frequency sinusoids per channel.
fn smooth_image(b: i64, h: i64, w: i64, seed: u64) -> Tensor {
    let mut rng = Lcg(seed);
    let mut data = Vec::with_capacity((b * 3 * h * w) as usize);
    for _ in 0..b * 3 {
        let waves: Vec<(f64, f64, f64)> = (0..3)
            .map(|_| {
                let angle = rng.next() * std::f64::consts::TAU;
                let period = 10.0 + 15.0 * rng.next();
                (angle.cos() / period, angle.sin() / period, rng.next() * std::f64::consts::TAU)
            })
            .collect();
        for y in 0..h {
            for x in 0..w {
                let s: f64 = waves.iter().map(|(kx, ky, p)| (std::f64::consts::TAU * (kx * x as f64 + ky * y as f64) + p).sin()).sum();
                data.push((0.5 + 0.4 * s / 3.0) as f32);
            }
        }
    }
    Tensor::from_slice(&data).view([b, 3, h, w])
}

/// An image `[1, 3, h, w]` whose every column has its own random colour (vertical stripes).
fn stripes(h: i64, w: i64, seed: u64) -> (Tensor, Vec<[f32; 3]>) {
    let mut rng = Lcg(seed);
    let cols: Vec<[f32; 3]> = (0..w).map(|_| [rng.next() as f32, rng.next() as f32, rng.next() as f32]).collect();
    let mut data = Vec::new();
    for c in 0..3 {
        for _ in 0..h {
            for col in &cols {
                data.push(col[c]);
            }
        }
    }
    (Tensor::from_slice(&data).view([1, 3, h, w]), cols)
}

fn at(v: &[f32], c: i64, y: i64, x: i64, h: i64, w: i64) -> f32 {
    v[((c * h + y) * w + x) as usize]
}

#[test]
fn backprojection_and_projection_follow_the_pinhole_model() {
    one_thread();
    let (h, w) = (8, 32);
    let k = intrinsics(1, 40.0, 50.0, 15.0, 3.0);
    let depth = Tensor::full([1, 1, h, w], 2.0, F);
    let points = backproject(&depth, &k.inverse()).unwrap();
    let p = values(&points);
    // Pixel (u=20, v=7): X = (20-15)/40*2 = 0.25, Y = (7-3)/50*2 = 0.16, Z = 2.
    let (u, v) = (20, 7);
    assert!((at(&p, 0, v, u, h, w) - 0.25).abs() < 1e-6);
    assert!((at(&p, 1, v, u, h, w) - 0.16).abs() < 1e-6);
    assert!((at(&p, 2, v, u, h, w) - 2.0).abs() < 1e-6);
    // The principal point (15, 3) back-projects onto the optical axis. X there is 2 (15 (1/40) -
    // 15/40): a cancellation of two 0.375 terms of libtorch's K^-1 and matmul (whose kernels and
    // FMA use vary by CPU), so it is 0 only to a few ulps of 0.75 (6e-8 each); 1e-6, as above.
    assert!(at(&p, 0, 3, 15, h, w).abs() < 1e-6 && at(&p, 1, 3, 15, h, w).abs() < 1e-6);
    // Projection undoes it: integer pixel centres come back.
    let xy = values(&project(&points, &k).unwrap());
    for y in 0..h {
        for x in 0..w {
            assert!((at(&xy, 0, y, x, h, w) - x as f32).abs() < 1e-4);
            assert!((at(&xy, 1, y, x, h, w) - y as f32).abs() < 1e-4);
        }
    }
}

#[test]
fn identity_pose_warps_an_image_onto_itself() {
    one_thread();
    let (b, h, w) = (2, 48, 64);
    let image = smooth_image(b, h, w, 7);
    let depth = uniform(&[b, 1, h, w], 0.5, 3.5, 1);
    let k = intrinsics(b, 60.0, 58.0, 31.7, 23.2);
    let (warped, valid) = warp(&image, &depth, &translation(b, 0.0, 0.0, 0.0), &k).unwrap();
    assert_eq!(warped.size(), vec![b, 3, h, w]);
    assert_eq!(valid.size(), vec![b, 1, h, w]);
    let interior = |t: &Tensor| t.narrow(2, 2, h - 4).narrow(3, 2, w - 4);
    let diff = scalar(&(interior(&warped) - interior(&image)).abs().max());
    // The round trip K (z K^-1 x) / z lands within f32 rounding of the pixel: in the worst case of
    // any summation order or FMA use (libtorch's K^-1 and matmul kernels differ by CPU), ~2.5e-5 px
    // from a few ulps of the <= 63 px coordinates at K^-1, the matmuls, the division and the grid's
    // [-1, 1] normalisation; times the image's slope of at most 0.25 a pixel, 6e-6 (1.5e-6 measured).
    assert!(diff < 1e-5, "max abs diff {diff}");
    assert_eq!(scalar(&interior(&valid).min()), 1.0);
}

/// Tolerance of the stripe tests. Stripes change by up to 1 from one column to the next, so the
/// sampled position's f32 rounding passes 1:1 into the values: the position goes through libtorch's
/// K^-1, two 3x3 matmuls (whose order and FMA use differ by CPU), the division and the grid's
/// [-1, 1] normalisation, each adding a few ulps of its <= 64 px intermediates (3.8e-6 px a half
/// ulp): up to ~1.5e-5 in the worst case. 5e-5 leaves 3x (1.5e-6 measured) and still fails a
/// position 1e-4 px off wherever neighbouring stripes differ by more than a half.
const STRIPE_TOL: f32 = 5e-5;

#[test]
fn translation_in_front_of_a_plane_shifts_by_fx_t_over_z() {
    one_thread();
    // fx 48, plane z = 2 m, t_x = 0.125 m: exactly 3 pixels.
    let (h, w) = (12, 32);
    let (source, cols) = stripes(h, w, 3);
    let depth = Tensor::full([1, 1, h, w], 2.0, F);
    let k = intrinsics(1, 48.0, 40.0, 15.3, 5.6);
    let (warped, valid) = warp(&source, &depth, &translation(1, 0.125, 0.0, 0.0), &k).unwrap();
    let (wv, vv) = (values(&warped), values(&valid));
    for c in 0..3 {
        for y in 0..h {
            for x in 0..w {
                let expect = cols[(x + 3).min(w - 1) as usize][c as usize];
                let got = at(&wv, c, y, x, h, w);
                assert!((got - expect).abs() < STRIPE_TOL, "c{c} y{y} x{x}: {got} vs {expect}");
            }
        }
    }
    for y in 0..h {
        for x in 0..w {
            let v = at(&vv, 0, y, x, h, w);
            if x + 3 < w - 1 {
                assert_eq!(v, 1.0, "x{x} should be valid");
            } else if x + 3 > w - 1 {
                assert_eq!(v, 0.0, "x{x} projects outside");
            }
        }
    }
    // Negative translation shifts the other way: t_x = -0.0833.. m with fx 48 at z 2 = -2 px.
    let (warped, _) = warp(&source, &depth, &translation(1, -2.0 * 2.0 / 48.0, 0.0, 0.0), &k).unwrap();
    let wv = values(&warped);
    for x in 0..w {
        let expect = cols[(x - 2).max(0) as usize][1];
        assert!((at(&wv, 1, 4, x, h, w) - expect).abs() < STRIPE_TOL);
    }
}

#[test]
fn vertical_translation_shifts_rows_by_fy_t_over_z() {
    one_thread();
    // Horizontal stripes (the stripe image transposed), fy 40, z 4 m, t_y 0.2 m: 2 rows.
    let (h, w) = (24, 10);
    let (cols_img, rows) = stripes(w, h, 11);
    let source = cols_img.transpose(2, 3).contiguous();
    let depth = Tensor::full([1, 1, h, w], 4.0, F);
    let k = intrinsics(1, 30.0, 40.0, 4.5, 11.5);
    let (warped, _) = warp(&source, &depth, &translation(1, 0.0, 0.2, 0.0), &k).unwrap();
    let wv = values(&warped);
    for y in 0..h {
        let expect = rows[(y + 2).min(h - 1) as usize][2];
        assert!((at(&wv, 2, y, 5, h, w) - expect).abs() < STRIPE_TOL);
    }
}

#[test]
fn fractional_shift_matches_manual_bilinear_interpolation() {
    one_thread();
    // fx 40, z 2, t_x 0.0625: 1.25 pixels.
    let (h, w) = (6, 20);
    let (source, cols) = stripes(h, w, 5);
    let depth = Tensor::full([1, 1, h, w], 2.0, F);
    let k = intrinsics(1, 40.0, 40.0, 9.5, 2.5);
    let (warped, _) = warp(&source, &depth, &translation(1, 0.0625, 0.0, 0.0), &k).unwrap();
    let wv = values(&warped);
    for c in 0..3 {
        for x in 0..w - 2 {
            let expect = 0.75 * cols[(x + 1) as usize][c as usize] + 0.25 * cols[(x + 2) as usize][c as usize];
            let got = at(&wv, c, 3, x, h, w);
            assert!((got - expect).abs() < STRIPE_TOL, "c{c} x{x}: {got} vs {expect}");
        }
    }
}

#[test]
fn a_nan_coordinate_samples_nan_and_the_others_are_unchanged() {
    one_thread();
    let (h, w) = (4, 5);
    let image = Tensor::arange(3 * h * w, F).view([1, 3, h, w]);
    // A 2x3 grid of pixel coordinates, x then y, one of them NaN; then a NaN pose's whole warp.
    let xy = Tensor::from_slice(&[1.0f32, 2.0, f32::NAN, 0.0, 3.0, 4.0, 2.0, 1.0, 0.0, 3.0, 2.0, 0.0]).view([1, 2, 2, 3]);
    let v = values(&sample_bilinear(&image, &xy).unwrap());
    for c in 0..3 {
        let plane = &v[(c * 6) as usize..(c * 6 + 6) as usize];
        assert!(plane[2].is_nan(), "channel {c}: {plane:?}");
        // (x, y) = (1, 2), (2, 1), (0, 3), (3, 2), (4, 0): the image's values there.
        for (i, (x, y)) in [(0usize, (1, 2)), (1, (2, 1)), (3, (0, 3)), (4, (3, 2)), (5, (4, 0))] {
            assert_eq!(plane[i], (c * h * w + y * w + x) as f32, "channel {c}, sample {i}");
        }
    }
    let all_nan = Tensor::full([1, 2, h, w], f64::NAN, F);
    assert!(values(&sample_bilinear(&image, &all_nan).unwrap()).iter().all(|x| x.is_nan()));
}

#[test]
fn warped_values_stay_within_the_source_range_and_valid_is_binary() {
    one_thread();
    for seed in 0..4u64 {
        tch::manual_seed(seed as i64);
        let (b, h, w) = (2, 20, 24);
        let source = smooth_image(b, h, w, seed + 100);
        let depth = Tensor::rand([b, 1, h, w], F) * 5.0 + 0.05;
        let pose = translation(b, 0.3 * (seed as f64 - 1.5), -0.2, 0.1 * seed as f64 - 0.5);
        let k = intrinsics(b, 20.0, 20.0, 11.5, 9.5);
        let (warped, valid) = warp(&source, &depth, &pose, &k).unwrap();
        assert!(scalar(&warped.min()) >= scalar(&source.min()) - 1e-6);
        assert!(scalar(&warped.max()) <= scalar(&source.max()) + 1e-6);
        let v = values(&valid);
        assert!(v.iter().all(|&x| x == 0.0 || x == 1.0));
    }
}

#[test]
fn ssim_of_an_image_with_itself_is_one_and_with_its_negation_is_low() {
    one_thread();
    let image = smooth_image(2, 20, 30, 9);
    let texture = (&image + uniform(&[2, 3, 20, 30], 0.0, 0.5, 13)) / 1.5;
    for x in [&image, &texture] {
        let s = ssim(x, x).unwrap();
        assert_eq!(s.size(), x.size());
        assert!(scalar(&(s - 1.0).abs().max()) < 1e-6);
    }
    // The photographic negative 1 - x (images live in [0, 1]): anti-correlated structure.
    // (Not -x: there the luminance and structure factors are both negative and SSIM stays high.)
    let negated: Tensor = 1.0f64 - &texture;
    let s = ssim(&texture, &negated).unwrap();
    let mean = scalar(&s.mean(Kind::Float));
    assert!(mean < -0.5, "mean SSIM with the negative {mean}");
    assert!(scalar(&s.max()) < 0.5);
    // Symmetric in its arguments.
    let swapped = ssim(&negated, &texture).unwrap();
    assert!(scalar(&(swapped - s).abs().max()) < 1e-6);
}

#[test]
fn ssim_matches_a_hand_computed_window() {
    one_thread();
    let (h, w) = (5, 6);
    let x = uniform(&[1, 1, h, w], 0.0, 1.0, 17);
    let y = uniform(&[1, 1, h, w], 0.0, 1.0, 19);
    let (xv, yv) = (values(&x), values(&y));
    let (cy, cx) = (2, 3);
    let (mut mx, mut my, mut mxx, mut myy, mut mxy) = (0f64, 0f64, 0f64, 0f64, 0f64);
    for dy in -1..=1 {
        for dx in -1..=1 {
            let i = ((cy + dy) * w + cx + dx) as usize;
            let (a, b) = (xv[i] as f64, yv[i] as f64);
            mx += a / 9.0;
            my += b / 9.0;
            mxx += a * a / 9.0;
            myy += b * b / 9.0;
            mxy += a * b / 9.0;
        }
    }
    let (vx, vy, cxy) = (mxx - mx * mx, myy - my * my, mxy - mx * my);
    let expect = (2.0 * mx * my + SSIM_C1) * (2.0 * cxy + SSIM_C2) / ((mx * mx + my * my + SSIM_C1) * (vx + vy + SSIM_C2));
    // The formula, in f64: libtorch's order of the same sums differs from this loop's by rounding
    // (~1e-16) only. In f32 the window sums and E[x^2] - mu^2 carry up to ~8 roundings each (up to
    // ~4e-7 on each variance and the covariance), which SSIM divides by vx + vy + C2 (0.13 here,
    // checked): below ~1e-5 in the worst case of any summation order (4e-7 measured), and 1e-4 is
    // still ~100x below what swapping C1 and C2 moves here (1e-2).
    eprintln!("window: vx {vx:.3} vy {vy:.3} cxy {cxy:.3}");
    assert!(vx + vy > 0.1, "window variances {vx} {vy}: too flat for an f32 comparison");
    for (kind, tol) in [(Kind::Double, 1e-12), (Kind::Float, 1e-4)] {
        let s = Vec::<f64>::try_from(ssim(&x.to_kind(kind), &y.to_kind(kind)).unwrap().to_kind(Kind::Double).flatten(0, -1)).unwrap();
        let got = s[(cy * w + cx) as usize];
        eprintln!("{kind:?}: |ssim - hand| {:.2e}", (got - expect).abs());
        assert!((got - expect).abs() < tol, "{kind:?}: {got} vs {expect}");
    }
}

#[test]
fn photometric_parts_sum_channels_and_average_pixels() {
    one_thread();
    // Flat images: SSIM = (2*0.15 + C1) / (0.34 + C1); three channels of (1 - SSIM) / 2. In f64
    // exactly (to 1e-12). In f32 the covariances E[xy] - mu_x mu_y of the flat images cancel to
    // rounding instead of 0 (those of the 0.5 image are exact): the 9-term window sums of 0.3, 0.09
    // and 0.15 carry up to 8 roundings each, ~1.4e-7 on sigma_xy and ~1.3e-7 on sigma_y, which SSIM
    // divides by C2 = 9e-4 (the same happens in KBNet): (2 * 1.4e-7 + 1.3e-7) / C2 = 4.6e-4 on the
    // structure factor, times 1.5 * 0.88 on the term, 6e-4 whatever the summation order; so 1e-3
    // in f32 (2.2e-5 measured here; a bound between the two would be read off one machine's run).
    // The colour term has no cancellation: 1e-6 in both.
    let s = (0.3 + SSIM_C1) / (0.34 + SSIM_C1);
    for (kind, tol) in [(Kind::Double, 1e-12f64), (Kind::Float, 1e-3)] {
        let target = Tensor::full([2, 3, 6, 8], 0.5, (kind, Device::Cpu));
        let warped = Tensor::full([2, 3, 6, 8], 0.3, (kind, Device::Cpu));
        let (color, structure) = photometric_parts(&target, &warped, None, SsimBorder::Reflect).unwrap();
        assert!((scalar(&color) - 0.6).abs() < 1e-6);
        assert!((scalar(&structure) - 3.0 * (1.0 - s) / 2.0).abs() < tol, "{kind:?}");
        let loss = photometric_loss(&target, &warped, None, SsimBorder::Reflect, 0.15, 0.95).unwrap();
        assert!((scalar(&loss) - (0.15 * 0.6 + 0.95 * 1.5 * (1.0 - s))).abs() < tol);
    }

    // Masking: the left half of the warped image is right, the right half off by 0.2; a mask
    // over the left half sees no colour error, no mask sees half of 0.6.
    let half = Tensor::cat(&[Tensor::full([1, 3, 6, 4], 0.5, F), Tensor::full([1, 3, 6, 4], 0.3, F)], 3);
    let mask = Tensor::cat(&[Tensor::ones([1, 1, 6, 4], F), Tensor::zeros([1, 1, 6, 4], F)], 3);
    let target1 = Tensor::full([1, 3, 6, 8], 0.5, F);
    let (masked, _) = photometric_parts(&target1, &half, Some(&mask), SsimBorder::Reflect).unwrap();
    let (unmasked, _) = photometric_parts(&target1, &half, None, SsimBorder::Reflect).unwrap();
    assert!(scalar(&masked).abs() < 1e-7);
    assert!((scalar(&unmasked) - 0.3).abs() < 1e-6);
    // An empty mask contributes 0, not NaN.
    let (empty, empty_s) = photometric_parts(&target1, &half, Some(&mask.zeros_like()), SsimBorder::Reflect).unwrap();
    assert_eq!((scalar(&empty), scalar(&empty_s)), (0.0, 0.0));
}

/// One 8x8 sparse depth map with points at (row, col): (1,1) 2.5, (1,5) 1.0, (6,2) 3.0, and the
/// planted outlier (2,2) 6.0, which sits 5 m behind (1,5) inside its 7x7 window.
fn planted_sparse() -> (Tensor, Tensor) {
    let mut z = vec![0f32; 64];
    for &(r, c, v) in &[(1, 1, 2.5f32), (1, 5, 1.0), (6, 2, 3.0), (2, 2, 6.0)] {
        z[r * 8 + c] = v;
    }
    let z = Tensor::from_slice(&z).view([1, 1, 8, 8]);
    let valid = z.gt(0.0).to_kind(Kind::Float);
    (z, valid)
}

#[test]
fn outlier_removal_drops_exactly_the_planted_outlier() {
    one_thread();
    let (z, valid) = planted_sparse();
    let (clean, keep) = remove_outliers(&z, &valid, 7, 1.5).unwrap();
    let mut expect = values(&valid);
    expect[2 * 8 + 2] = 0.0;
    assert_eq!(values(&keep), expect);
    let mut expect_z = values(&z);
    expect_z[2 * 8 + 2] = 0.0;
    assert_eq!(values(&clean), expect_z);
    // (1,1) is exactly 1.5 m above (1,5)'s ... no: (1,1) and (1,5) are 4 columns apart, outside
    // each other's 7x7 windows. Check the boundary directly: 1.5 m above the window minimum stays.
    let mut edge = vec![0f32; 16];
    edge[0] = 1.0;
    edge[5] = 2.5;
    edge[15] = 2.6;
    let edge = Tensor::from_slice(&edge).view([1, 1, 4, 4]);
    let (_, keep) = remove_outliers(&edge, &edge.gt(0.0).to_kind(Kind::Float), 3, 1.5).unwrap();
    let k = values(&keep);
    assert_eq!((k[0], k[5], k[15]), (1.0, 1.0, 1.0), "2.6 at (3,3) is outside (0,0)'s 3x3 window");
    let (_, keep) = remove_outliers(&edge, &edge.gt(0.0).to_kind(Kind::Float), 7, 1.5).unwrap();
    let k = values(&keep);
    assert_eq!((k[0], k[5], k[15]), (1.0, 1.0, 0.0));
    // Kernel 1 keeps everything; even kernels and negative thresholds are configuration errors.
    let (_, keep) = remove_outliers(&z, &valid, 1, 1.5).unwrap();
    assert_eq!(values(&keep), values(&valid));
    assert!(matches!(remove_outliers(&z, &valid, 4, 1.5), Err(LossError::Config(_))));
    assert!(matches!(remove_outliers(&z, &valid, 7, -1.0), Err(LossError::Config(_))));
}

#[test]
fn sparse_term_is_exact_on_a_hand_made_example() {
    one_thread();
    let (z, valid) = planted_sparse();
    let depth = Tensor::full([1, 1, 8, 8], 2.0, F);
    // Before outlier removal: (0.5 + 1 + 1 + 4) / 4.
    let raw = sparse_depth_loss(&depth, &z, &valid).unwrap();
    assert!((scalar(&raw) - 6.5 / 4.0).abs() < 1e-6);
    let (clean, keep) = remove_outliers(&z, &valid, 7, 1.5).unwrap();
    let l = sparse_depth_loss(&depth, &clean, &keep).unwrap();
    assert!((scalar(&l) - 2.5 / 3.0).abs() < 1e-6);

    // Per-image normalisation, then the batch mean: image 0 has one point off by 2, image 1 three
    // points off by 0, 0, 3: (2/1 + 3/3) / 2 = 1.5 (a pooled count would give 5/4).
    let mut s = vec![0f32; 2 * 16];
    s[5] = 3.0;
    s[16 + 1] = 1.0;
    s[16 + 6] = 1.0;
    s[16 + 11] = 4.0;
    let s = Tensor::from_slice(&s).view([2, 1, 4, 4]);
    let l = sparse_depth_loss(&Tensor::ones([2, 1, 4, 4], F), &s, &s.gt(0.0).to_kind(Kind::Float)).unwrap();
    assert!((scalar(&l) - 1.5).abs() < 1e-6);

    // No features at all: 0 with a finite gradient.
    let d = Tensor::ones([1, 1, 4, 4], F).set_requires_grad(true);
    let zero = Tensor::zeros([1, 1, 4, 4], F);
    let l = sparse_depth_loss(&d, &zero, &zero).unwrap();
    assert_eq!(scalar(&l), 0.0);
    l.backward();
    assert_eq!(scalar(&d.grad().abs().sum(Kind::Float)), 0.0);
}

#[test]
fn smoothness_is_zero_for_constant_depth_and_exact_for_ramps() {
    one_thread();
    let (h, w) = (8, 16);
    let image = smooth_image(1, h, w, 4);
    let flat = Tensor::full([1, 1, h, w], 3.0, F);
    assert_eq!(scalar(&smoothness_loss(&flat, &image).unwrap()), 0.0);

    let xs = Tensor::arange(w, F).view([1, 1, 1, w]).expand([1, 1, h, w], false);
    let ys = Tensor::arange(h, F).view([1, 1, h, 1]).expand([1, 1, h, w], false);
    let ramp_x = &xs * 0.25 + 1.0;
    let flat_image = Tensor::full([1, 3, h, w], 0.4, F);
    // Constant image: weights 1, |dz/dx| = 0.25 everywhere, dz/dy = 0.
    assert!((scalar(&smoothness_loss(&ramp_x, &flat_image).unwrap()) - 0.25).abs() < 1e-6);
    // Image ramp of 0.05 per column in two channels and 0.2 in the third: mean |dI/dx| = 0.1.
    let image_ramp = Tensor::cat(&[&xs * 0.05, &xs * 0.05, &xs * 0.2], 1);
    let expect = 0.25 * (-0.1f64).exp();
    assert!((scalar(&smoothness_loss(&ramp_x, &image_ramp).unwrap()) - expect).abs() < 1e-6);
    // A depth ramp along y under an image that varies only along x: the y weights are 1.
    let ramp_y = &ys * 0.5;
    assert!((scalar(&smoothness_loss(&ramp_y, &image_ramp).unwrap()) - 0.5).abs() < 1e-6);
}

#[test]
fn weights_and_config_defaults_and_serde() {
    one_thread();
    let p = LossWeights::default();
    assert_eq!((p.w_p, p.w_s, p.w_l, p.w_1, p.w_2), (1.0, 0.6, 0.04, 0.15, 0.95));
    let r = LossWeights::released();
    assert_eq!((r.w_p, r.w_s, r.w_l, r.w_1, r.w_2), (1.0, 2.0, 2.0, 0.15, 0.95));
    let c = LossConfig::default();
    assert_eq!((c.outlier_kernel_size, c.outlier_threshold_m, c.mask_photometric), (7, 1.5, false));
    assert_eq!(LossConfig::released().weights, r);
    let json = serde_json::to_string(&LossConfig::released()).unwrap();
    assert_eq!(serde_json::from_str::<LossConfig>(&json).unwrap(), LossConfig::released());
    // Missing fields take the paper's values; unknown fields are rejected.
    let partial: LossConfig = serde_json::from_str(r#"{"weights": {"w_s": 2.0}}"#).unwrap();
    assert_eq!(partial.weights, LossWeights { w_s: 2.0, ..LossWeights::paper() });
    assert!(serde_json::from_str::<LossWeights>(r#"{"w_x": 1.0}"#).is_err());
}

/// A consistent toy scene: a textured target frame on a plane at `z_true`, and two neighbours
/// rendered by warping with the true depth (so the photometric loss is minimal at `z_true`).
struct Scene {
    image: Tensor,
    neighbours: Vec<(Tensor, Tensor)>,
    k: Tensor,
}

fn plane_scene(h: i64, w: i64, z_true: f64) -> Scene {
    let k = intrinsics(1, 40.0, 40.0, (w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let depth = Tensor::full([1, 1, h, w], z_true, F);
    // The scene texture is what the target camera sees; each neighbour image is the texture
    // seen from a camera translated by t, i.e. the target warped by the inverse motion.
    let image = smooth_image(1, h, w, 21);
    let neighbours = [0.1, -0.1]
        .iter()
        .map(|&t| {
            // I_src(x) = I_t(x - fx t / z) : warp the target with the pose source -> target.
            let (src, _) = warp(&image, &depth, &translation(1, -t, 0.0, 0.0), &k).unwrap();
            (src, translation(1, t, 0.0, 0.0))
        })
        .collect();
    Scene { image, neighbours, k }
}

/// The loss inputs of `scene` with `depth` predicted and `sparse` as the features' depth.
fn scene_inputs<'a>(scene: &'a Scene, depth: &'a Tensor, sparse: &'a Tensor, neighbours: &'a [Neighbour<'a>]) -> LossInputs<'a> {
    LossInputs { image: &scene.image, depth, sparse_depth: sparse, validity: None, intrinsics: &scene.k, neighbours }
}

#[test]
fn total_loss_reports_every_term_and_combines_them_with_the_weights() {
    one_thread();
    let (h, w) = (16, 24);
    let scene = plane_scene(h, w, 2.0);
    let mut sparse = vec![0f32; (h * w) as usize];
    sparse[(5 * w + 5) as usize] = 2.5; // off by 0.5
    sparse[(10 * w + 20) as usize] = 1.5; // off by 0.5
    sparse[(6 * w + 6) as usize] = 9.0; // outlier: 6.5 m behind (5,5)
    let sparse = Tensor::from_slice(&sparse).view([1, 1, h, w]);
    let depth = Tensor::full([1, 1, h, w], 2.0, F).set_requires_grad(true);
    let neighbours: Vec<Neighbour> = scene.neighbours.iter().map(|(i, p)| Neighbour { image: i, pose_target_to_source: p }).collect();
    let inputs = scene_inputs(&scene, &depth, &sparse, &neighbours);
    for config in [LossConfig::paper(), LossConfig::released(), LossConfig { mask_photometric: true, ..LossConfig::paper() }] {
        let terms = total_loss(&inputs, &config).unwrap();
        let v = terms.to_host().unwrap();
        let wt = config.weights;
        assert_eq!((v.feature_pixels, v.outliers_removed), (2, 1));
        assert!((v.sparse - 0.5).abs() < 1e-6);
        assert_eq!(v.smoothness, 0.0);
        assert!((v.photometric - (wt.w_1 * v.color + wt.w_2 * v.structure)).abs() < 1e-6);
        let expect = wt.w_p * v.photometric + wt.w_s * v.sparse + wt.w_l * v.smoothness;
        assert!((scalar(&terms.total) - expect).abs() < 1e-6);
        assert_eq!(v.total, scalar(&terms.total));
        assert_eq!(terms.warped.len(), 2);
        // Shift of 2 px each way: 2 of 24 columns leave the image per neighbour.
        assert!((v.valid_fraction - 22.0 / 24.0).abs() < 0.05, "{}", v.valid_fraction);
        if config.mask_photometric {
            // At the true depth the valid pixels reconstruct the target (up to resampling).
            assert!(v.color < 0.02, "masked colour error {}", v.color);
        }
    }
}

/// The region restricts the mean: corrupting the target outside it (beyond SSIM's 3x3 window)
/// leaves the term bit-identical, while the same corruption moves the unrestricted term; with no
/// region it is the training loss's photometric term exactly.
#[test]
fn neighbour_photometric_ignores_pixels_outside_its_region() {
    one_thread();
    let (h, w) = (16, 24);
    let scene = plane_scene(h, w, 2.0);
    let depth = Tensor::full([1, 1, h, w], 2.4, F); // a wrong depth: the term is not zero
    let neighbours: Vec<Neighbour> = scene.neighbours.iter().map(|(i, p)| Neighbour { image: i, pose_target_to_source: p }).collect();
    let columns = Tensor::arange(w, (Kind::Int64, Device::Cpu)).view([1, 1, 1, w]).expand([1, 1, h, w], false);
    let region = columns.lt(12).to_kind(Kind::Float);
    let corrupted = scene.image.where_self(&columns.lt(13), &(1.0 - &scene.image));
    for config in [LossConfig::paper(), LossConfig { mask_photometric: true, ..LossConfig::paper() }] {
        let term = |image: &Tensor, region: Option<&Tensor>| {
            let p = neighbour_photometric(image, &depth, &neighbours, &scene.k, region, &config).unwrap();
            (scalar(&p.weighted), scalar(&p.color), scalar(&p.structure))
        };
        let inside = term(&scene.image, Some(&region));
        assert!(inside.0 > 0.01, "{inside:?}");
        assert_eq!(inside, term(&corrupted, Some(&region)));
        let everywhere = term(&scene.image, None);
        assert!(term(&corrupted, None).0 > everywhere.0 + 0.05);
        let wt = config.weights;
        assert!((inside.0 - (wt.w_1 * inside.1 + wt.w_2 * inside.2)).abs() < 1e-6);

        let sparse = Tensor::zeros([1, 1, h, w], F);
        let inputs = scene_inputs(&scene, &depth, &sparse, &neighbours);
        assert_eq!(total_loss(&inputs, &config).unwrap().to_host().unwrap().photometric, everywhere.0);
    }
}

#[test]
fn bad_input_is_a_typed_error_not_a_panic() {
    one_thread();
    let k = intrinsics(1, 10.0, 10.0, 4.0, 4.0);
    let image = Tensor::zeros([1, 3, 8, 8], F);
    let depth = Tensor::ones([1, 1, 8, 8], F);
    let pose = translation(1, 0.0, 0.0, 0.0);
    assert!(matches!(warp(&image, &Tensor::ones([1, 2, 8, 8], F), &pose, &k), Err(LossError::Shape { .. })));
    assert!(matches!(warp(&Tensor::zeros([1, 3, 8, 7], F), &depth, &pose, &k), Err(LossError::Shape { .. })));
    assert!(matches!(warp(&image, &depth, &Tensor::eye(4, F).view([1, 4, 4]).repeat([2, 1, 1]), &k), Err(LossError::Shape { .. })));
    assert!(matches!(warp(&image.to_kind(Kind::Double), &depth, &pose, &k), Err(LossError::Kind { .. })));
    assert!(matches!(backproject(&Tensor::ones([1, 1, 1, 8], F), &k), Err(LossError::TooSmall { .. })));
    assert!(matches!(ssim(&image, &Tensor::zeros([1, 3, 8, 9], F)), Err(LossError::Shape { .. })));
    assert!(matches!(smoothness_loss(&depth, &Tensor::zeros([2, 3, 8, 8], F)), Err(LossError::Shape { .. })));
    let bad = LossConfig { weights: LossWeights { w_p: f64::NAN, ..LossWeights::paper() }, ..LossConfig::paper() };
    let inputs = LossInputs { image: &image, depth: &depth, sparse_depth: &depth, validity: None, intrinsics: &k, neighbours: &[] };
    assert!(matches!(total_loss(&inputs, &bad), Err(LossError::Config(_))));
    // No neighbours is allowed: only the sparse and smoothness terms remain.
    let terms = total_loss(&inputs, &LossConfig::paper()).unwrap().to_host().unwrap();
    assert_eq!((terms.photometric, terms.valid_fraction), (0.0, 1.0));
}

#[test]
fn gradients_are_finite_for_tiny_depth_and_projections_leaving_the_image() {
    one_thread();
    tch::manual_seed(3);
    let (b, h, w) = (2, 16, 20);
    let image = smooth_image(b, h, w, 1);
    let k = intrinsics(b, 20.0, 20.0, 9.5, 7.5);
    // Depth from 1e-6 m to 10 m, including a region of tiny depth.
    let raw = Tensor::rand([b, 1, h, w], F) * 10.0;
    let tiny = Tensor::full([b, 1, h, 5], 1e-6, F);
    let depth_init = Tensor::cat(&[tiny, raw.narrow(3, 5, w - 5)], 3);
    let sparse = (Tensor::rand([b, 1, h, w], F).gt(0.8).to_kind(Kind::Float)) * (Tensor::rand([b, 1, h, w], F) * 8.0);
    let poses = [
        translation(b, 5.0, 0.0, 0.0),  // everything leaves the image
        translation(b, 0.0, 0.1, -3.0), // many points end up behind the camera
        translation(b, 0.0, 0.0, 0.0),
    ];
    let neighbours_img = [smooth_image(b, h, w, 2), smooth_image(b, h, w, 3), smooth_image(b, h, w, 4)];
    let neighbours: Vec<Neighbour> =
        poses.iter().zip(&neighbours_img).map(|(p, i)| Neighbour { image: i, pose_target_to_source: p }).collect();
    for config in [LossConfig::paper(), LossConfig { mask_photometric: true, ..LossConfig::released() }] {
        let depth = depth_init.copy().set_requires_grad(true);
        let inputs =
            LossInputs { image: &image, depth: &depth, sparse_depth: &sparse, validity: None, intrinsics: &k, neighbours: &neighbours };
        let terms = total_loss(&inputs, &config).unwrap();
        assert!(scalar(&terms.total).is_finite());
        let values = terms.to_host().unwrap();
        for v in [values.photometric, values.sparse, values.smoothness, values.valid_fraction] {
            assert!(v.is_finite());
        }
        assert!(values.valid_fraction < 0.9);
        terms.total.backward();
        let g = depth.grad();
        assert_eq!(g.isfinite().all().int64_value(&[]), 1, "non-finite gradient");
        assert!(scalar(&g.abs().sum(Kind::Float)) > 0.0);
    }
}

#[test]
fn photometric_loss_pulls_a_wrong_plane_depth_toward_the_truth() {
    one_thread();
    let (h, w) = (24, 32);
    let z_true = 2.0;
    let scene = plane_scene(h, w, z_true);
    for z_init in [3.0, 1.5] {
        let vs = nn::VarStore::new(Device::Cpu);
        // Optimise log-depth of the plane so the step size is relative.
        let log_z = vs.root().var("log_z", &[1], nn::Init::Const(f64::ln(z_init)));
        let mut opt = nn::Adam::default().build(&vs, 0.03).unwrap();
        let mut losses = Vec::new();
        for _ in 0..120 {
            let depth = log_z.exp().view([1, 1, 1, 1]).expand([1, 1, h, w], false);
            let mut loss = Tensor::zeros([], F);
            for (src, pose) in &scene.neighbours {
                let (warped, _) = warp(src, &depth, pose, &scene.k).unwrap();
                loss += photometric_loss(&scene.image, &warped, None, SsimBorder::Valid, 0.15, 0.95).unwrap();
            }
            losses.push(scalar(&loss));
            opt.zero_grad();
            loss.backward();
            opt.step();
        }
        let z = scalar(&log_z.exp().squeeze());
        assert!((z - z_true).abs() < 0.1 * (z_init - z_true).abs(), "from {z_init}: ended at {z}");
        assert!(losses.last().unwrap() < &(0.5 * losses[0]), "loss {} -> {}", losses[0], losses.last().unwrap());
    }
}
