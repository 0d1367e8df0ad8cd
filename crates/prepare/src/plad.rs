//! PLAD, the authors' release: per sequence `image/`, `ground_truth/`, `sparse_depth/`,
//! `validity_map/` (PNG, VOID conventions) and `mesh_uv/` (CSV, three `x,y` rows per triangle,
//! the authors' mesh). Features are the SLAM's own, recovered from its sparse depth, and the mesh
//! is its `mesh_uv` triangles with each vertex's depth looked up in that sparse depth (not a new
//! Delaunay of the features).
//!
//! The release has no line list: the SLAM drew its lines into the sparse depth as pixel runs.
//! [`points_and_lines`] splits the valid pixels (valid in `validity_map`, depth > 0) back into
//! points and lines:
//! 1. 8-connected components of valid pixels.
//! 2. A component holding a pixel whose 8 neighbours are all valid is a blob, not a drawn line
//!    (crossing one-pixel lines never fill a 3x3 block): all its pixels are points.
//! 3. A component of fewer than [`LINE_MIN_PIXELS`] (5) pixels: each of its pixels is a point (an
//!    isolated pixel is one point; a short blob gives all its pixels, none merged).
//! 4. Otherwise its principal axis (PCA of the pixel positions): it is *straight* when every pixel
//!    lies within 1.0 px of the axis, the spread along the axis is at least 4 times that across it
//!    (square root of the eigenvalue ratio) and its two extreme pixels along the axis are at least
//!    5 pixels apart (Chebyshev, both counted). A straight component is a line from those two
//!    extreme pixels, each endpoint's depth that pixel's sparse depth, **if** its depths fit a
//!    straight 3D segment: inverse depth affine in the position along the axis (least squares),
//!    every pixel within 3% + 2/256 m of the fit. A straight component that fails the depth test
//!    (a depth jump, two surfaces) is kept as points, all its pixels.
//! 5. A component that is not straight (bent, an L, crossing lines) is split across the axis at the
//!    pixel farthest from it (at the median position along the axis when that pixel is an extreme
//!    one); each part's 8-connected components go through steps 3-5 again, at most 8 levels deep,
//!    after which what is left is points. So a curved run becomes several shorter chords, or
//!    points, never one line.
//!
//! Lines are ranked longest first, points in raster order (farthest-point order under a finite
//! budget, as they carry no response); the features JSON is the budget's pool of them. The points
//! are only the pixels that did not become lines, so P (points only) and P+L differ on PLAD as in
//! the paper.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use structmdc_features::{
    read_depth_png_sized, read_intrinsics, read_validity_png_sized, select_features, DepthMap, FeatureBudget, FrameFeatures, Intrinsics,
    LineFeature, PointFeature, Split,
};
use structmdc_mesh::{depth_lookup, mesh_from_uv_triangles, read_mesh_uv_csv};

use crate::common::{depth_points, list_dir, masked_depth, probe_image_size, read_rgb_at, run_and_finish, RunSpec};
use crate::engine::{validate_common, FrameDone, Job, PrepareReport, StageSeconds};
use crate::error::{FrameError, PrepareError, Result};
use crate::frame::{budget_input, rasterize_sketch, spread_order, write_frame, FrameOut, Source};
use crate::PreparePladConfig;

/// PLAD's native image size (its [`Intrinsics::PLAD`] refer to it).
pub const PLAD_SIZE: [u32; 2] = [1280, 720];

#[derive(Serialize)]
struct Hashed<'a> {
    dataset: &'static str,
    version: &'static str,
    root: &'a Path,
    test_sequences: &'a [String],
    image_size: Option<[u32; 2]>,
    mode: crate::FillMode,
    budget: &'a structmdc_features::FeatureBudget,
    layout: u32,
}

struct PladFrame {
    dir: PathBuf,
    timestamp: String,
}

/// Sequence folders: children of `root` (or of its children, for a release unpacked into
/// `train/` and `test/`) that hold an `image/` folder.
fn find_sequences(root: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    for d in list_dir(root)?.into_iter().filter(|p| p.is_dir()) {
        if d.join("image").is_dir() {
            out.push(d);
        } else {
            out.extend(list_dir(&d)?.into_iter().filter(|p| p.join("image").is_dir()));
        }
    }
    let mut seqs: Vec<(String, PathBuf)> =
        out.into_iter().filter_map(|p| Some((p.file_name()?.to_str()?.to_string(), p.clone()))).collect();
    seqs.sort();
    if let Some(w) = seqs.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(PrepareError::Dataset {
            root: root.to_path_buf(),
            message: format!("sequence {} appears twice: {} and {}", w[0].0, w[0].1.display(), w[1].1.display()),
        });
    }
    Ok(seqs)
}

/// Prepares PLAD into the prepared layout. Sequences named in `test_sequences` form the test
/// split, the others the training split (triplets in file-name order, offset `cfg.offset`).
pub fn prepare_plad(cfg: &PreparePladConfig) -> Result<PrepareReport> {
    let started = Instant::now();
    validate_common(&cfg.out, cfg.offset, &cfg.root)?;
    crate::engine::validate_image_size(cfg.image_size)?;
    cfg.budget.validate().map_err(PrepareError::Config)?;
    let seqs = find_sequences(&cfg.root)?;
    if seqs.is_empty() {
        return Err(PrepareError::Dataset { root: cfg.root.clone(), message: "no sequence folder with an image/ folder inside".into() });
    }
    let mut jobs = Vec::new();
    let mut frames = Vec::new();
    let mut per_split = [0usize; 2];
    for (name, dir) in &seqs {
        let split = if cfg.test_sequences.iter().any(|t| t == name) { Split::Test } else { Split::Train };
        for p in list_dir(&dir.join("image"))? {
            if p.extension().and_then(|e| e.to_str()) != Some("png") {
                continue;
            }
            let Some(ts) = p.file_stem().and_then(|s| s.to_str()) else { continue };
            let n = &mut per_split[split as usize];
            if cfg.run.limit.is_some_and(|l| *n >= l) {
                continue;
            }
            *n += 1;
            let file = |kind: &str, ext: &str| dir.join(kind).join(format!("{ts}.{ext}"));
            let inputs = vec![
                file("image", "png"),
                file("ground_truth", "png"),
                file("sparse_depth", "png"),
                file("validity_map", "png"),
                file("mesh_uv", "csv"),
                file("mesh_uv", "txt"),
                dir.join("K.txt"),
            ];
            jobs.push(Job::new(name.clone(), ts.to_string(), split, frames.len()).with_inputs(inputs));
            frames.push(PladFrame { dir: dir.clone(), timestamp: ts.to_string() });
        }
    }
    let size = probe_image_size(cfg.image_size, frames.iter().map(|f| f.dir.join("image").join(format!("{}.png", f.timestamp))));
    let hashed = Hashed {
        dataset: "plad",
        version: env!("CARGO_PKG_VERSION"),
        root: &cfg.root,
        test_sequences: &cfg.test_sequences,
        image_size: cfg.image_size,
        mode: cfg.mode,
        budget: &cfg.budget,
        layout: crate::engine::LAYOUT,
    };
    let spec = RunSpec { dataset: "plad", out: &cfg.out, run: &cfg.run, offset: cfg.offset, budget: cfg.budget, started };
    run_and_finish(spec, cfg, &hashed, &jobs, |job| prepare_frame(cfg, &job.sequence, &frames[job.index], size))
}

fn prepare_frame(cfg: &PreparePladConfig, sequence: &str, f: &PladFrame, size: Option<[u32; 2]>) -> Result<FrameDone, FrameError> {
    let mut sec = StageSeconds::default();
    let t = Instant::now();
    let file = |kind: &str, ext: &str| f.dir.join(kind).join(format!("{}.{ext}", f.timestamp));
    let image = file("image", "png");
    let rgb = read_rgb_at(&image, size)?;
    let (w, h) = rgb.dimensions();
    let gt_path = file("ground_truth", "png");
    read_depth_png_sized(&gt_path, w, h)?;
    let sparse = read_depth_png_sized(file("sparse_depth", "png"), w, h)?;
    let validity = read_validity_png_sized(file("validity_map", "png"), w, h)?;
    let sparse = masked_depth(sparse, &validity);
    let k_path = f.dir.join("K.txt");
    let k = if k_path.is_file() {
        read_intrinsics(&k_path)?
    } else {
        // The release's constant K, at this image size.
        Intrinsics::PLAD.scaled(f64::from(w) / f64::from(PLAD_SIZE[0]), f64::from(h) / f64::from(PLAD_SIZE[1]))
    };
    let uv_csv = file("mesh_uv", "csv");
    let uv_path = if uv_csv.is_file() || !file("mesh_uv", "txt").is_file() { uv_csv } else { file("mesh_uv", "txt") };
    let triangles = read_mesh_uv_csv(&uv_path).map_err(|e| FrameError::about(&uv_path, e))?;
    sec.read = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let (points, lines) = points_and_lines(&sparse);
    // A finite budget keeps a spread-out prefix of the SLAM points (they have no response); lines
    // are ranked longest first.
    let points = match cfg.budget.max_features {
        Some(m) => spread_order(points, w, h, Some(m)),
        None => points,
    };
    let mut features = FrameFeatures::new(w, h, k);
    (features.points, features.lines) = pool(points, lines, &cfg.budget);
    sec.detect = t.elapsed().as_secs_f64();
    let input = budget_input(&features, &cfg.budget);
    let t = Instant::now();
    let mesh = mesh_from_uv_triangles(&triangles, depth_lookup(&sparse));
    sec.mesh = t.elapsed().as_secs_f64();
    let sketch = rasterize_sketch(&input, mesh, cfg.mode, &structmdc_mesh::MeshConfig::default(), &mut sec);
    let out = FrameOut {
        sequence,
        timestamp: &f.timestamp,
        image: Source::File(&image),
        ground_truth: Source::File(&gt_path),
        intrinsics: Source::Data(&k),
        pose: None,
        features: &features,
        input: &input,
        sketch: &sketch,
    };
    write_frame(&cfg.out, &out, cfg.run.hard_link, None, sec)
}

/// Components of at least this many pixels may become lines.
pub(crate) const LINE_MIN_PIXELS: usize = 5;
/// Most perpendicular distance of a line's pixels from its principal axis, pixels.
const LINE_MAX_OFFSET_PX: f64 = 1.0;
/// Least elongation (square root of the covariance's eigenvalue ratio) of a line's pixels.
const LINE_MIN_ELONGATION: f64 = 4.0;
/// Depth tolerance of a line's pixels against the straight-3D-segment fit: relative part ...
const LINE_DEPTH_REL_TOL: f64 = 0.03;
/// ... plus this absolute part (two steps of the 1/256 m PNG quantisation), metres.
const LINE_DEPTH_ABS_TOL: f64 = 2.0 / 256.0;
/// Most levels of splitting of a bent component.
const LINE_MAX_SPLITS: u32 = 8;

/// A pixel of the sparse depth: position and depth.
#[derive(Clone, Copy)]
struct Px {
    x: i64,
    y: i64,
    z: f64,
}

/// 8-connected components of `pixels` (each a list of indices into it), in order of their first
/// pixel.
fn components(pixels: &[Px]) -> Vec<Vec<usize>> {
    let index: std::collections::HashMap<(i64, i64), usize> = pixels.iter().enumerate().map(|(i, p)| ((p.x, p.y), i)).collect();
    let mut seen = vec![false; pixels.len()];
    let mut out = Vec::new();
    for s in 0..pixels.len() {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        let mut comp = vec![s];
        let mut k = 0;
        while k < comp.len() {
            let p = pixels[comp[k]];
            k += 1;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(&j) = index.get(&(p.x + dx, p.y + dy)) {
                        if !seen[j] {
                            seen[j] = true;
                            comp.push(j);
                        }
                    }
                }
            }
        }
        comp.sort_unstable();
        out.push(comp);
    }
    out
}

/// Centroid and unit principal axis of `pixels`, and the covariance's two eigenvalues (major first).
fn principal_axis(pixels: &[Px]) -> ((f64, f64), (f64, f64), f64, f64) {
    let n = pixels.len() as f64;
    let (mx, my) = pixels.iter().fold((0.0, 0.0), |a, p| (a.0 + p.x as f64, a.1 + p.y as f64));
    let (mx, my) = (mx / n, my / n);
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in pixels {
        let (dx, dy) = (p.x as f64 - mx, p.y as f64 - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    let (sxx, syy, sxy) = (sxx / n, syy / n, sxy / n);
    let half = (sxx - syy) / 2.0;
    let r = half.hypot(sxy);
    let (l1, l2) = ((sxx + syy) / 2.0 + r, ((sxx + syy) / 2.0 - r).max(0.0));
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    ((mx, my), (angle.cos(), angle.sin()), l1, l2)
}

/// Whether the depths of `pixels` fit a straight 3D segment: inverse depth affine in the position
/// `t` along the segment (perspective projection keeps 1/z linear along an image line), by least
/// squares, every pixel within `LINE_DEPTH_REL_TOL * z + LINE_DEPTH_ABS_TOL` of the fit.
fn depth_is_straight(pixels: &[Px], t: &[f64]) -> bool {
    let n = pixels.len() as f64;
    let (st, sw) = (t.iter().sum::<f64>() / n, pixels.iter().map(|p| 1.0 / p.z).sum::<f64>() / n);
    let (mut stt, mut stw) = (0.0, 0.0);
    for (p, &ti) in pixels.iter().zip(t) {
        stt += (ti - st) * (ti - st);
        stw += (ti - st) * (1.0 / p.z - sw);
    }
    let b = if stt > 0.0 { stw / stt } else { 0.0 };
    let a = sw - b * st;
    pixels.iter().zip(t).all(|(p, &ti)| {
        let w = a + b * ti;
        w > 0.0 && (1.0 / w - p.z).abs() <= LINE_DEPTH_REL_TOL * p.z + LINE_DEPTH_ABS_TOL
    })
}

/// Sorts one component into lines and points (see the module docs); `level` counts splits.
fn classify(pixels: Vec<Px>, level: u32, points: &mut Vec<Px>, lines: &mut Vec<LineFeature>) {
    if pixels.len() < LINE_MIN_PIXELS {
        points.extend(pixels);
        return;
    }
    let ((mx, my), (ux, uy), l1, l2) = principal_axis(&pixels);
    let t: Vec<f64> = pixels.iter().map(|p| (p.x as f64 - mx) * ux + (p.y as f64 - my) * uy).collect();
    let off: Vec<f64> = pixels.iter().map(|p| ((p.x as f64 - mx) * -uy + (p.y as f64 - my) * ux).abs()).collect();
    let (far, &max_off) = off.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
    let elongated = l2 == 0.0 || (l1 / l2).sqrt() >= LINE_MIN_ELONGATION;
    if max_off <= LINE_MAX_OFFSET_PX && elongated {
        let (i0, _) = t.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
        let (i1, _) = t.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
        let (s, e) = (pixels[i0], pixels[i1]);
        let long_enough = ((e.x - s.x).abs().max((e.y - s.y).abs()) as usize) + 1 >= LINE_MIN_PIXELS;
        if long_enough {
            if depth_is_straight(&pixels, &t) {
                lines
                    .push(LineFeature::new(PointFeature::new(s.x as f64, s.y as f64, s.z), PointFeature::new(e.x as f64, e.y as f64, e.z)));
            } else {
                points.extend(pixels);
            }
            return;
        }
    }
    if level >= LINE_MAX_SPLITS {
        points.extend(pixels);
        return;
    }
    // Bent (or crossing) runs: split across the axis at the pixel farthest from it (at the median
    // when that pixel is an extreme one), and sort each part's components again.
    let mut cut = t[far];
    let below = t.iter().filter(|&&v| v < cut).count();
    if below == 0 || below == pixels.len() {
        let mut sorted = t.clone();
        sorted.sort_by(f64::total_cmp);
        cut = sorted[sorted.len() / 2];
    }
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for (p, v) in pixels.into_iter().zip(t) {
        if v < cut {
            a.push(p)
        } else {
            b.push(p)
        }
    }
    for part in [a, b] {
        if part.is_empty() {
            continue;
        }
        for c in components(&part) {
            classify(c.into_iter().map(|i| part[i]).collect(), level + 1, points, lines);
        }
    }
}

/// Splits the valid pixels of a sparse depth into SLAM points and line features (module docs):
/// points in raster order, lines longest first.
pub(crate) fn points_and_lines(sparse: &DepthMap) -> (Vec<PointFeature>, Vec<LineFeature>) {
    let pixels: Vec<Px> = depth_points(sparse).into_iter().map(|p| Px { x: p.x as i64, y: p.y as i64, z: p.z }).collect();
    let valid: std::collections::HashSet<(i64, i64)> = pixels.iter().map(|p| (p.x, p.y)).collect();
    let mut pts = Vec::new();
    let mut lines = Vec::new();
    for c in components(&pixels) {
        let comp: Vec<Px> = c.into_iter().map(|i| pixels[i]).collect();
        // A filled 3x3 neighbourhood is no drawn line (crossing 1-px lines never make one).
        let blob = comp.iter().any(|p| (-1..=1).all(|dy| (-1..=1).all(|dx| valid.contains(&(p.x + dx, p.y + dy)))));
        if blob {
            pts.extend(comp);
        } else {
            classify(comp, 0, &mut pts, &mut lines);
        }
    }
    pts.sort_by_key(|p| (p.y, p.x));
    let points = pts.into_iter().map(|p| PointFeature::new(p.x as f64, p.y as f64, p.z)).collect();
    let mut ranked: Vec<(usize, LineFeature)> = lines.into_iter().enumerate().collect();
    ranked.sort_by(|a, b| b.1.length().total_cmp(&a.1.length()).then(a.0.cmp(&b.0)));
    (points, ranked.into_iter().map(|l| l.1).collect())
}

/// The stored pool for `budget` (as `structmdc_detect::budget::select` keeps it): the union, in
/// rank order, of P's points, the first `max_features` lines and P+L's selection.
fn pool(points: Vec<PointFeature>, lines: Vec<LineFeature>, budget: &FeatureBudget) -> (Vec<PointFeature>, Vec<LineFeature>) {
    if budget.max_features.is_none() {
        return (points, lines);
    }
    let p_only = select_features(&points, &[], budget, false);
    let l_only = select_features(&[], &lines, budget, true);
    let both = select_features(&points, &lines, budget, true);
    let mut keep_p = vec![false; points.len()];
    p_only.points.iter().chain(&both.points).for_each(|&i| keep_p[i] = true);
    let mut keep_l = vec![false; lines.len()];
    l_only.lines.iter().chain(&both.lines).for_each(|&i| keep_l[i] = true);
    let points = points.into_iter().zip(keep_p).filter(|p| p.1).map(|p| p.0).collect();
    let lines = lines.into_iter().zip(keep_l).filter(|l| l.1).map(|l| l.0).collect();
    (points, lines)
}
