//! One frame's structural sketch and its outputs in the prepared layout
//! (`docs/prepared-layout.md`), shared by the three datasets.

use std::path::Path;
use std::time::Instant;

use structmdc_features::{
    write_depth_png, write_features_json, write_intrinsics, write_mask_png8, write_rgb, write_validity_png, DepthMap,
    FrameFeatures, Intrinsics, Mask, RgbImage,
};
use structmdc_mesh::{write_mesh_uv_csv, Mesh};
use structmdc_mesh::MeshConfig;
use structmdc_raster::{rasterize, sparse_depth, FillMode, SparseOptions};

use crate::engine::{FrameDone, FrameStats, StageSeconds};
use crate::error::FrameError;
use crate::link::link_or_copy;

/// An input that is either an existing file (linked or copied) or decoded data (written).
pub(crate) enum Source<'a, T> {
    File(&'a Path),
    Data(&'a T),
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

/// Everything one frame writes.
pub(crate) struct FrameOut<'a> {
    pub sequence: &'a str,
    pub timestamp: &'a str,
    pub image: Source<'a, RgbImage>,
    pub ground_truth: Source<'a, DepthMap>,
    pub intrinsics: Source<'a, Intrinsics>,
    pub pose: Option<&'a Path>,
    pub features: &'a FrameFeatures,
    pub sketch: &'a Sketch,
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
    let (seq, ts) = (f.sequence, f.timestamp);
    let rel = |kind: &str, ext: &str| format!("{seq}/{kind}/{ts}.{ext}");
    let mut outputs = Vec::with_capacity(10);
    let mut put = |r: String| -> std::path::PathBuf {
        let p = out.join(&r);
        outputs.push(r);
        p
    };

    let p = put(rel("image", "png"));
    match f.image {
        Source::File(src) => link_or_copy(src, &p, hard_link)?,
        Source::Data(img) => write_rgb(&p, img)?,
    }
    let p = put(rel("ground_truth", "png"));
    match f.ground_truth {
        Source::File(src) => link_or_copy(src, &p, hard_link)?,
        Source::Data(d) => write_depth_png(&p, d)?,
    }
    let p = put(format!("{seq}/K.txt"));
    match f.intrinsics {
        Source::File(src) => link_or_copy(src, &p, hard_link)?,
        Source::Data(k) => write_intrinsics(&p, k)?,
    }
    if let Some(src) = f.pose {
        let p = put(rel("absolute_pose", "txt"));
        link_or_copy(src, &p, hard_link)?;
    }
    let p = put(rel("features", "json"));
    write_features_json(&p, f.features)?;
    let s = f.sketch;
    let p = put(rel("sparse_depth", "png"));
    write_depth_png(&p, &s.sparse)?;
    let p = put(rel("validity_map", "png"));
    write_validity_png(&p, &s.validity)?;
    let p = put(rel("mesh_depth", "png"));
    write_depth_png(&p, &s.mesh_depth)?;
    let p = put(rel("mesh_mask", "png"));
    write_mask_png8(&p, &s.mesh_mask)?;
    let p = put(rel("mesh_uv", "csv"));
    write_mesh_uv_csv(&p, &s.mesh).map_err(|e| FrameError::about(&p, e))?;
    seconds.write += t.elapsed().as_secs_f64();

    let stats = FrameStats {
        points: f.features.points.len(),
        lines: f.features.lines.len(),
        sparse_pixels: s.validity.count(),
        mesh_pixels: s.mesh_mask.count(),
        triangles: s.mesh.triangles.len(),
        detect,
        mesh: serde_json::to_value(&s.mesh.stats).unwrap_or_default(),
        seconds,
    };
    Ok(FrameDone { stats, outputs })
}
