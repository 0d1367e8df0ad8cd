//! Shared by the mesh tests.
#![allow(dead_code)]

use structmdc_mesh::Mesh;

/// Every feature is kept or dropped for a counted reason; stats agree with the mesh; every index is
/// a vertex.
pub fn accounted(m: &Mesh) {
    let s = &m.stats;
    assert_eq!(s.points_in, s.points_kept + s.points_dropped.total(), "{s:?}");
    assert_eq!(s.lines_in, s.lines_kept + s.lines_dropped.total(), "{s:?}");
    assert_eq!(s.vertices, m.vertices.len());
    assert_eq!(s.triangles, m.triangles.len());
    let n = m.vertices.len() as u32;
    assert!(m.triangles.iter().flatten().chain(m.constraint_edges.iter().flatten()).all(|&i| i < n));
}
