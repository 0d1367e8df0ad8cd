//! One frame's structural sketch and its outputs in the prepared layout
//! (`docs/prepared-layout.md`), shared by the three datasets.

use std::path::Path;
use std::time::Instant;

use structmdc_features::{
    apply_budget, write_depth_png, write_features_json, write_intrinsics, write_mask_png8, write_rgb, write_validity_png, DepthMap,
    FeatureBudget, FileKind, FrameFeatures, Intrinsics, Mask, PointFeature, PreparedFrame, RgbImage,
};
use structmdc_mesh::{build_mesh, write_mesh_uv_csv, Mesh, MeshConfig};
use structmdc_raster::{rasterize, sparse_depth, FillMode, SparseOptions};

use crate::engine::{FrameDone, FrameStats, StageSeconds};
use crate::error::FrameError;
use crate::link::link_or_copy;

/// An input that is either an existing file (linked or copied) or decoded data (written).
pub(crate) enum Source<'a, T> {
    File(&'a Path),
    Data(&'a T),
}

/// The paper's P+L+M input of a frame: the budget's points-and-lines selection of the stored pool
/// (what the sparse depth, validity and mesh files show).
pub(crate) fn budget_input(pool: &FrameFeatures, budget: &FeatureBudget) -> FrameFeatures {
    apply_budget(pool, budget, true)
}

/// Points in farthest-point order, for point sets without a response to rank them by (VOID's VIO
/// points, PLAD's SLAM pixels): first the point nearest the image centre, then each time the one
/// farthest from all chosen so far (ties: the earlier in `points`). Only the first `limit` are
/// ordered (`O(n * limit)`); the rest follow in their given order. Deterministic.
pub(crate) fn spread_order(points: Vec<PointFeature>, width: u32, height: u32, limit: Option<usize>) -> Vec<PointFeature> {
    let n = points.len();
    let k = limit.unwrap_or(n).min(n);
    if k == 0 {
        return points;
    }
    let (cx, cy) = (f64::from(width.saturating_sub(1)) / 2.0, f64::from(height.saturating_sub(1)) / 2.0);
    let d2 = |a: &PointFeature, x: f64, y: f64| (a.x - x).powi(2) + (a.y - y).powi(2);
    let argmax = |v: &[f64], taken: &[bool]| {
        let mut best: Option<usize> = None;
        for i in 0..v.len() {
            if !taken[i] && best.is_none_or(|b| v[i] > v[b]) {
                best = Some(i);
            }
        }
        best
    };
    let mut taken = vec![false; n];
    // Nearest to the centre: the largest negative distance.
    let centre: Vec<f64> = points.iter().map(|p| -d2(p, cx, cy)).collect();
    let mut order = Vec::with_capacity(n);
    let mut dist = vec![f64::INFINITY; n];
    let mut next = argmax(&centre, &taken);
    while let Some(i) = next {
        taken[i] = true;
        order.push(i);
        if order.len() == k {
            break;
        }
        let (x, y) = (points[i].x, points[i].y);
        for (j, p) in points.iter().enumerate() {
            dist[j] = dist[j].min(d2(p, x, y));
        }
        next = argmax(&dist, &taken);
    }
    order.extend((0..n).filter(|&i| !taken[i]));
    order.into_iter().map(|i| points[i]).collect()
}

/// Mesh depth, mesh mask, sparse depth (points and line pixels) and its validity map.
pub(crate) struct Sketch {
    pub mesh: Mesh,
    pub mesh_depth: DepthMap,
    pub mesh_mask: Mask,
    pub sparse: DepthMap,
    pub validity: Mask,
}

/// Rasterises `mesh` into mesh depth and draws the features' sparse depth (points and line
/// pixels, features validated by the mesh's rules in `validation`).
pub(crate) fn rasterize_sketch(
    features: &FrameFeatures,
    mesh: Mesh,
    mode: FillMode,
    validation: &MeshConfig,
    seconds: &mut StageSeconds,
) -> Sketch {
    let t = Instant::now();
    let md = rasterize(&mesh, features.width, features.height, mode);
    let (sparse, validity) = sparse_depth(features, SparseOptions { lines: true, validation: *validation });
    seconds.raster += t.elapsed().as_secs_f64();
    Sketch { mesh, mesh_depth: md.depth, mesh_mask: md.mask, sparse, validity }
}

/// The budgeted P+L+M input of `features` and its structural sketch: the CDT of the input
/// (`mesh_cfg`, also the features' validation for the sparse depth), rasterised with `mode`.
/// Meshing errors blame `blame` (the frame's main input).
pub(crate) fn cdt_sketch(
    features: &FrameFeatures,
    budget: &FeatureBudget,
    mesh_cfg: &MeshConfig,
    mode: FillMode,
    blame: &Path,
    seconds: &mut StageSeconds,
) -> Result<(FrameFeatures, Sketch), FrameError> {
    let t = Instant::now();
    let input = budget_input(features, budget);
    let mesh = build_mesh(&input, mesh_cfg).map_err(|e| FrameError::about(blame, e))?;
    seconds.mesh = t.elapsed().as_secs_f64();
    let sketch = rasterize_sketch(&input, mesh, mode, mesh_cfg, seconds);
    Ok((input, sketch))
}

/// A frame's sparse depth, validity and mesh files.
pub(crate) enum Maps<'a> {
    /// Made here from the P+L+M input: every map written, `mesh_uv` from the mesh's triangles.
    Sketch(&'a Sketch),
    /// A release's own maps, used as given (the authors' processed VOID): its mesh depth and
    /// validity map carried (linked or copied, so byte for byte theirs), the sparse depth (its mesh
    /// depth at the valid pixels: the feature depths its sketch wrote there) and the mesh mask
    /// (mesh depth > 0) written. There are no triangles, so no `mesh_uv`.
    Release { mesh_depth: &'a Path, validity: &'a Path, sparse: &'a DepthMap, mesh_mask: &'a Mask },
}

/// Everything one frame writes.
pub(crate) struct FrameOut<'a> {
    pub sequence: &'a str,
    pub timestamp: &'a str,
    pub image: Source<'a, RgbImage>,
    pub ground_truth: Source<'a, DepthMap>,
    pub intrinsics: Source<'a, Intrinsics>,
    pub pose: Option<&'a Path>,
    /// The stored pool (features JSON).
    pub features: &'a FrameFeatures,
    /// The budgeted P+L+M input (what the sketch was made from).
    pub input: &'a FrameFeatures,
    pub maps: Maps<'a>,
}

/// Writes a frame's outputs; returns them (relative to `out`) and the frame's statistics.
pub(crate) fn write_frame(
    out: &Path,
    f: &FrameOut<'_>,
    hard_link: bool,
    detect: Option<structmdc_detect::SamplingStats>,
    mut seconds: StageSeconds,
) -> Result<FrameDone, FrameError> {
    let t = Instant::now();
    let frame = PreparedFrame::new(f.sequence, f.timestamp);
    let mut outputs = Vec::with_capacity(10);
    let mut put = |r: String| -> std::path::PathBuf {
        let p = out.join(&r);
        outputs.push(r);
        p
    };
    let rel = |kind: FileKind| frame.relative(kind);

    let p = put(rel(FileKind::Image));
    match f.image {
        Source::File(src) => link_or_copy(src, &p, hard_link)?,
        Source::Data(img) => write_rgb(&p, img)?,
    }
    let p = put(rel(FileKind::GroundTruth));
    match f.ground_truth {
        Source::File(src) => link_or_copy(src, &p, hard_link)?,
        Source::Data(d) => write_depth_png(&p, d)?,
    }
    let p = put(frame.intrinsics_relative());
    match f.intrinsics {
        Source::File(src) => link_or_copy(src, &p, hard_link)?,
        Source::Data(k) => write_intrinsics(&p, k)?,
    }
    if let Some(src) = f.pose {
        let p = put(rel(FileKind::AbsolutePose));
        link_or_copy(src, &p, hard_link)?;
    }
    let p = put(rel(FileKind::Features));
    write_features_json(&p, f.features)?;
    let (sparse_pixels, mesh_pixels, triangles, mesh) = match &f.maps {
        Maps::Sketch(s) => {
            let p = put(rel(FileKind::SparseDepth));
            write_depth_png(&p, &s.sparse)?;
            let p = put(rel(FileKind::ValidityMap));
            write_validity_png(&p, &s.validity)?;
            let p = put(rel(FileKind::MeshDepth));
            write_depth_png(&p, &s.mesh_depth)?;
            let p = put(rel(FileKind::MeshMask));
            write_mask_png8(&p, &s.mesh_mask)?;
            let p = put(rel(FileKind::MeshUv));
            write_mesh_uv_csv(&p, &s.mesh).map_err(|e| FrameError::about(&p, e))?;
            (s.validity.count(), s.mesh_mask.count(), s.mesh.triangles.len(), s.mesh.stats.clone())
        }
        Maps::Release { mesh_depth, validity, sparse, mesh_mask } => {
            let p = put(rel(FileKind::SparseDepth));
            write_depth_png(&p, sparse)?;
            let p = put(rel(FileKind::ValidityMap));
            link_or_copy(validity, &p, hard_link)?;
            let p = put(rel(FileKind::MeshDepth));
            link_or_copy(mesh_depth, &p, hard_link)?;
            let p = put(rel(FileKind::MeshMask));
            write_mask_png8(&p, mesh_mask)?;
            let valid = sparse.data.iter().filter(|&&z| z > 0.0).count();
            (valid, mesh_mask.count(), 0, structmdc_mesh::MeshStats::default())
        }
    };
    seconds.write += t.elapsed().as_secs_f64();

    let stats = FrameStats {
        points: f.features.points.len(),
        lines: f.features.lines.len(),
        input_points: f.input.points.len(),
        input_lines: f.input.lines.len(),
        sparse_pixels,
        mesh_pixels,
        triangles,
        detect,
        mesh,
        seconds,
    };
    Ok(FrameDone { stats, outputs })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_order_starts_at_the_centre_and_goes_far() {
        let p = |x: f64, y: f64| PointFeature::new(x, y, 1.0);
        // Raster order, as a sparse depth map lists them.
        let pts = vec![p(0.0, 0.0), p(1.0, 0.0), p(50.0, 0.0), p(99.0, 0.0), p(49.0, 40.0), p(0.0, 79.0), p(99.0, 79.0)];
        let o = spread_order(pts.clone(), 100, 80, None);
        assert_eq!(o.len(), pts.len());
        assert_eq!((o[0].x, o[0].y), (49.0, 40.0));
        // The four corners come before the neighbour of one of them.
        assert!(o[1..5].iter().all(|q| (q.x == 0.0 || q.x == 99.0) && (q.y == 0.0 || q.y == 79.0)));
        assert_eq!((o[6].x, o[6].y), (1.0, 0.0));
        // A limit orders only the prefix; the rest keep their order.
        let o2 = spread_order(pts.clone(), 100, 80, Some(2));
        assert_eq!(o2[..2], o[..2]);
        assert_eq!(o2.len(), pts.len());
        assert!(spread_order(Vec::new(), 10, 10, None).is_empty());
    }
}
