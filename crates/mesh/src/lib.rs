//! # structmdc-mesh
//!
//! The mesh half of Struct-MDC's *structural sketch* (paper section III-B, spec section 2): a
//! constrained Delaunay triangulation (CDT) of a frame's point features and line-feature endpoints,
//! with the line segments as constraint edges, so that no triangle bridges a line (a depth
//! discontinuity or a crease the line detector saw). The raster crate turns the mesh into *mesh
//! depth*.
//!
//! What this crate adds on top of [`spade`]'s CDT, and why it is written here:
//! - **Validation with counted reasons.** Every input feature that does not make it into the mesh
//!   is counted in [`MeshStats`] under one reason (out of image, non-finite, non-positive or
//!   out-of-range depth, zero length, duplicate, occluded constraint). Nothing panics; a frame with
//!   fewer than three non-collinear vertices yields a [`Mesh`] without triangles and an
//!   [`EmptyReason`].
//! - **Endpoint deduplication** (vertices closer than [`MeshConfig::merge_distance`] merge).
//! - **Crossing lines with depth.** spade's `add_constraint` panics on crossing constraints and
//!   `add_constraint_and_split` only sees a position. We find the crossings (and T-junctions)
//!   ourselves first, apply the occlusion rule (where two crossing lines disagree in depth by more
//!   than [`MeshConfig::occlusion_tolerance`], the farther line's constraint is dropped), and split
//!   the kept lines at shared vertices whose depth is taken along the line, perspective-correct
//!   ([`LineFeature::depth_at`]: inverse depth linear in the image parameter). Any crossing that
//!   floating point still leaves for spade goes through `add_constraint_and_split` with a
//!   depth-aware vertex constructor, never through the panicking path.
//! - The authors' `mesh_uv` CSV format (three `x,y` rows per triangle) and a JSON dump.

mod build;
mod error;
mod io;

pub use build::{
    build_cdt, build_mesh, build_point_delaunay, classify_point, prepare_line, Cdt, CdtVertex,
};
pub use error::MeshError;
pub use io::{
    depth_lookup, mesh_from_uv_triangles, read_mesh_json, read_mesh_uv_csv, write_atomic,
    write_mesh_json, write_mesh_uv_csv, UvTriangle,
};

use serde::{Deserialize, Serialize};
pub use structmdc_features::{FrameFeatures, LineFeature, PointFeature};

/// A mesh vertex: pixel position `(x, y)` (pixel centres at integer coordinates) and z-depth in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeshVertex {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// The structural-sketch mesh of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    pub vertices: Vec<MeshVertex>,
    /// Indices into `vertices`; orientation is not guaranteed (the rasteriser accepts both).
    pub triangles: Vec<[u32; 3]>,
    /// Constraint edges (pieces of kept line features), as vertex index pairs.
    pub constraint_edges: Vec<[u32; 2]>,
    pub stats: MeshStats,
}

impl Mesh {
    /// A mesh without vertices (nothing valid in the frame).
    pub fn empty(stats: MeshStats) -> Self {
        Self { vertices: Vec::new(), triangles: Vec::new(), constraint_edges: Vec::new(), stats }
    }
}

/// Meshing options. The defaults are the spec's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MeshConfig {
    /// Vertices closer than this (pixels) are merged; 0 merges exact duplicates only.
    pub merge_distance: f64,
    /// Relative depth disagreement `|z1 - z2| / min(z1, z2)` at a line crossing above which the
    /// farther line's constraint is dropped (occlusion rule).
    pub occlusion_tolerance: f64,
    /// Depths outside `[min_depth, max_depth]` (metres) are rejected: they would under- or overflow
    /// once inverted or stored as f32.
    pub min_depth: f64,
    pub max_depth: f64,
    /// Clip lines that leave the image to the image rectangle (depth at the cut taken along the
    /// line) instead of dropping them.
    pub clip_lines: bool,
}

impl Default for MeshConfig {
    fn default() -> Self {
        Self { merge_distance: 0.5, occlusion_tolerance: 0.05, min_depth: 1e-6, max_depth: 1e6, clip_lines: true }
    }
}

/// Why a feature was left out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DropReason {
    OutOfImage,
    NonFinite,
    NonPositiveDepth,
    DepthOutOfRange,
    ZeroLength,
    Duplicate,
    OccludedConstraint,
}

/// Counts of dropped features, one field per [`DropReason`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DropCounts {
    pub out_of_image: usize,
    pub non_finite: usize,
    pub non_positive_depth: usize,
    pub depth_out_of_range: usize,
    pub zero_length: usize,
    pub duplicate: usize,
    pub occluded_constraint: usize,
}

impl DropCounts {
    pub fn add(&mut self, reason: DropReason) {
        match reason {
            DropReason::OutOfImage => self.out_of_image += 1,
            DropReason::NonFinite => self.non_finite += 1,
            DropReason::NonPositiveDepth => self.non_positive_depth += 1,
            DropReason::DepthOutOfRange => self.depth_out_of_range += 1,
            DropReason::ZeroLength => self.zero_length += 1,
            DropReason::Duplicate => self.duplicate += 1,
            DropReason::OccludedConstraint => self.occluded_constraint += 1,
        }
    }
    pub fn total(&self) -> usize {
        self.out_of_image
            + self.non_finite
            + self.non_positive_depth
            + self.depth_out_of_range
            + self.zero_length
            + self.duplicate
            + self.occluded_constraint
    }
}

/// Why a mesh has no triangles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EmptyReason {
    /// Fewer than 3 distinct valid vertices.
    TooFewVertices,
    /// All valid vertices lie on one line.
    Collinear,
}

/// What happened to a frame's features on the way into the mesh (lands in manifests).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshStats {
    pub points_in: usize,
    pub lines_in: usize,
    /// Points that became a vertex of their own.
    pub points_kept: usize,
    /// Lines whose constraint is in the mesh.
    pub lines_kept: usize,
    /// Dropped points by reason.
    pub points_dropped: DropCounts,
    /// Dropped lines by reason; an occluded line's endpoints stay as vertices, only its constraint goes.
    pub lines_dropped: DropCounts,
    /// Line endpoints merged into an existing vertex (not a dropped feature).
    pub endpoints_merged: usize,
    /// Lines clipped to the image rectangle.
    pub lines_clipped: usize,
    /// Vertices created at crossings of two kept lines.
    pub crossing_vertices: usize,
    /// Lines split at another line's endpoint lying on them (T-junctions, overlaps).
    pub junction_splits: usize,
    /// Vertices spade created for crossings our pre-pass did not see (floating-point residue).
    pub spade_split_vertices: usize,
    /// Triangles of a `mesh_uv` file dropped because a vertex had no depth.
    pub triangles_without_depth: usize,
    pub vertices: usize,
    pub triangles: usize,
    pub constraint_edges: usize,
    pub empty_reason: Option<EmptyReason>,
}
