//! Random and degenerate sketch inputs from a seed, shared by `tests/fuzz.rs` (bounded, in
//! `cargo test`) and `examples/fuzz_sketch.rs` (the long run): duplicate points, collinear runs,
//! zero-length lines, huge / tiny / non-finite coordinates and depths, points on the image
//! border, lines crossing at shared endpoints, T-junctions, and random mesh settings.

use structmdc_features::{FrameFeatures, Intrinsics, LineFeature, PointFeature};
use structmdc_mesh::MeshConfig;

pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn pick<T: Copy>(&mut self, v: &[T]) -> T {
        v[self.below(v.len() as u64) as usize]
    }
}

fn coord(r: &mut Rng, size: u32) -> f64 {
    let s = size as f64;
    match r.below(12) {
        0 => -0.5,
        1 => s - 0.5,
        2 => r.pick(&[f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300, 1e-300, -0.0, 5e-324]),
        3 => (r.below(size as u64 + 1) as f64).min(s - 1.0),
        4 => r.unit() * s * 3.0 - s,
        _ => r.unit() * (s + 1.0) - 0.5,
    }
}

fn depth(r: &mut Rng) -> f64 {
    match r.below(14) {
        0 => r.pick(&[0.0, -1.0, f64::NAN, f64::INFINITY, 1e-300, 1e300, 1e-7, 2e6]),
        1 => 1e-6,
        2 => 1e6,
        _ => 0.1 + r.unit() * 10.0,
    }
}

/// A frame and a mesh configuration from `seed`.
pub fn frame(seed: u64) -> (FrameFeatures, MeshConfig) {
    let mut r = Rng::new(seed);
    let (w, h) = match r.below(8) {
        0 => (1, 1),
        1 => (1 + r.below(4) as u32, 1 + r.below(4) as u32),
        _ => (2 + r.below(80) as u32, 2 + r.below(60) as u32),
    };
    let k = Intrinsics { fx: 50.0, fy: 50.0, cx: w as f64 / 2.0, cy: h as f64 / 2.0 };
    let mut ff = FrameFeatures::new(w, h, k);
    // A pool of positions reused by points and line endpoints: duplicates and shared endpoints.
    let pool: Vec<(f64, f64, f64)> = (0..1 + r.below(24)).map(|_| (coord(&mut r, w), coord(&mut r, h), depth(&mut r))).collect();
    let from_pool = |r: &mut Rng| pool[r.below(pool.len() as u64) as usize];
    for _ in 0..r.below(40) {
        let (x, y, z) = match r.below(4) {
            0 => from_pool(&mut r),
            _ => (coord(&mut r, w), coord(&mut r, h), depth(&mut r)),
        };
        ff.points.push(PointFeature::new(x, y, z));
    }
    // A collinear run now and then.
    if r.below(4) == 0 {
        let (y, z) = (coord(&mut r, h), depth(&mut r));
        for i in 0..3 + r.below(6) {
            ff.points.push(PointFeature::new(i as f64 * w as f64 / 8.0, y, z));
        }
    }
    for _ in 0..r.below(24) {
        let a = if r.below(2) == 0 { from_pool(&mut r) } else { (coord(&mut r, w), coord(&mut r, h), depth(&mut r)) };
        let b = match r.below(6) {
            0 => a, // zero length
            1 => (a.0 + r.unit() * 1e-9, a.1, a.2),
            2 => from_pool(&mut r),
            // Collinear with the last line (overlap) or through its midpoint (T-junction).
            3 => match ff.lines.last() {
                Some(l) => ((l.x_s + l.x_e) / 2.0, (l.y_s + l.y_e) / 2.0, l.z_s),
                None => a,
            },
            _ => (coord(&mut r, w), coord(&mut r, h), depth(&mut r)),
        };
        ff.lines.push(LineFeature::new(PointFeature::new(a.0, a.1, a.2), PointFeature::new(b.0, b.1, b.2)));
    }
    let cfg = MeshConfig {
        merge_distance: r.pick(&[0.0, 1e-20, 1e-9, 0.25, 0.5, 3.0, 1e6]),
        occlusion_tolerance: r.pick(&[0.0, 0.05, 10.0]),
        clip_lines: r.below(4) != 0,
        max_lines: r.pick(&[2000, 3, 0]),
        max_points: r.pick(&[20_000, 5]),
        ..MeshConfig::default()
    };
    (ff, cfg)
}
