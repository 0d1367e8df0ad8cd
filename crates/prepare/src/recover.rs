//! SLAM features recovered from a sparse depth into which the SLAM drew them: isolated pixels are
//! points, straight one-pixel runs whose depths fit a straight 3D segment are lines. Two releases
//! of the authors' have no feature list, only such maps: PLAD (its `sparse_depth` at valid
//! `validity_map` pixels) and their processed VOID (`void_parsed_line`: its `mesh_depth` at valid
//! `validity_map` pixels, where their sketch wrote the feature depths over the mesh).
//!
//! [`points_and_lines`] splits the valid pixels (depth > 0) back into points and lines:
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
//! [`recover_features`] ranks them as a features JSON holds them: lines longest first, points in
//! raster order (farthest-point order under a finite budget, as they carry no response), the pool
//! of the budget. The points are only the pixels that did not become lines, so P (points only) and
//! P+L differ on these releases as in the paper.

use structmdc_features::{select_features, DepthMap, FeatureBudget, FrameFeatures, Intrinsics, LineFeature, PointFeature};

use crate::common::depth_points;
use crate::frame::spread_order;

/// The features of a drawn sparse depth (`sparse`: 0 where nothing was drawn) of a `k` camera, as
/// the features JSON stores them for `budget` (module docs).
pub(crate) fn recover_features(sparse: &DepthMap, k: Intrinsics, budget: &FeatureBudget) -> FrameFeatures {
    let (w, h) = (sparse.width, sparse.height);
    let (points, lines) = points_and_lines(sparse);
    // A finite budget keeps a spread-out prefix of the SLAM points (they have no response); lines
    // are ranked longest first.
    let points = match budget.max_features {
        Some(m) => spread_order(points, w, h, Some(m)),
        None => points,
    };
    let mut features = FrameFeatures::new(w, h, k);
    (features.points, features.lines) = pool(points, lines, budget);
    features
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
