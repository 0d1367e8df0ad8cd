//! The CDT residual correction of a dense prediction: the prediction is moved to the mesh's vertex
//! depths at the vertices, and by the residual interpolated linearly in between.
//!
//! Why: the networks predict depth everywhere from the image and the sketch, but at the features
//! the depth is known, and inside the mesh's hull the mesh interpolates it well. The correction
//! keeps what the network adds between the features (its detail relative to the linear
//! interpolation of its own values at the vertices) and takes the mesh's values at them:
//! `corrected = pred + L(z_v - pred(v))`, `L` the image-linear fill of the mesh's triangles.
//! Outside the hull the prediction is unchanged. Not in the paper (a named option of `structmdc
//! eval`, docs/results/ablation-synth-small.md).

use structmdc_features::DepthMap;
use structmdc_mesh::Mesh;

use crate::raster::{rasterize, FillMode};

/// Bilinear sample of `map` at `(x, y)` (pixel centres at integers), clamped to the image.
fn sample_bilinear(map: &DepthMap, x: f64, y: f64) -> f64 {
    let (w, h) = (map.width as usize, map.height as usize);
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let at = |xx: usize, yy: usize| f64::from(map.data[yy * w + xx]);
    let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
    let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// Applies the correction to `pred` in place over `mesh` (in `pred`'s pixel coordinates) and
/// returns how many pixels it changed: those the mesh covers. A pixel whose corrected depth would
/// not be positive takes the mesh's depth there.
pub fn correct_by_vertex_residual(pred: &mut DepthMap, mesh: &Mesh) -> usize {
    if pred.width == 0 || pred.height == 0 || mesh.triangles.is_empty() {
        return 0;
    }
    let (w, h) = (pred.width, pred.height);
    // The prediction's values at the vertices, as a mesh of the same triangles (the network's
    // output is positive, so it rasterises as depth).
    let mut at_vertices = mesh.clone();
    for v in &mut at_vertices.vertices {
        v.z = sample_bilinear(pred, v.x, v.y).max(f64::MIN_POSITIVE);
    }
    let target = rasterize(mesh, w, h, FillMode::ImageLinear);
    let own = rasterize(&at_vertices, w, h, FillMode::ImageLinear);
    let mut changed = 0;
    for i in 0..pred.data.len() {
        if target.mask.data[i] && own.mask.data[i] {
            let corrected = pred.data[i] + (target.depth.data[i] - own.depth.data[i]);
            pred.data[i] = if corrected > 0.0 { corrected } else { target.depth.data[i] };
            changed += 1;
        }
    }
    changed
}

#[cfg(test)]
mod tests {
    use super::*;
    use structmdc_mesh::{MeshStats, MeshVertex};

    fn square(z: [f64; 4], size: f64) -> Mesh {
        let p = [(0.0, 0.0), (size, 0.0), (size, size), (0.0, size)];
        let vertices = p.iter().zip(z).map(|(&(x, y), z)| MeshVertex { x, y, z }).collect();
        Mesh { vertices, triangles: vec![[0, 1, 2], [0, 2, 3]], constraint_edges: vec![], stats: MeshStats::default() }
    }

    #[test]
    fn a_constant_offset_is_removed_and_the_detail_kept() {
        // The mesh says 2 m at every vertex; the network 2.5 m plus a bump at (4, 4).
        let (w, h) = (12u32, 12u32);
        let mesh = square([2.0; 4], 8.0);
        let bump = |x: u32, y: u32| if (x, y) == (4, 4) { 0.25f32 } else { 0.0 };
        let data = (0..h).flat_map(|y| (0..w).map(move |x| 2.5 + bump(x, y))).collect();
        let mut pred = DepthMap::from_vec(w, h, data);
        let covered = rasterize(&mesh, w, h, FillMode::ImageLinear).mask;
        let changed = correct_by_vertex_residual(&mut pred, &mesh);
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                // Covered: the offset is gone, the bump stays (exact in binary: 2.5 - 0.5 = 2).
                let expected = if covered.data[i] { 2.0 } else { 2.5 } + bump(x, y);
                assert_eq!(pred.data[i], expected, "({x}, {y}), covered {}", covered.data[i]);
            }
        }
        assert_eq!(changed, covered.data.iter().filter(|&&c| c).count());
        assert!(changed >= 64, "{changed} pixels covered");
    }

    #[test]
    fn at_the_vertices_the_corrected_depth_is_the_vertex_depth_and_a_linear_error_vanishes() {
        // The network errs by a plane in pixels (linear residual): the correction removes it
        // everywhere in the hull, to rounding.
        let (w, h) = (20u32, 20u32);
        let mesh = square([1.0, 1.5, 3.0, 2.0], 16.0);
        let truth = rasterize(&mesh, w, h, FillMode::ImageLinear);
        let err = |x: u32, y: u32| 0.01 * x as f32 - 0.02 * y as f32 + 0.3;
        let data = (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| {
            let i = (y * w + x) as usize;
            if truth.mask.data[i] {
                truth.depth.data[i] + err(x, y)
            } else {
                1.0
            }
        });
        let mut pred = DepthMap::from_vec(w, h, data.collect());
        correct_by_vertex_residual(&mut pred, &mesh);
        for i in 0..(w * h) as usize {
            if truth.mask.data[i] {
                assert!((pred.data[i] - truth.depth.data[i]).abs() < 1e-5, "pixel {i}: {} against {}", pred.data[i], truth.depth.data[i]);
            }
        }
        assert_eq!(pred.data[(16 * w + 16) as usize], 3.0);
    }

    #[test]
    fn an_empty_mesh_changes_nothing() {
        let mut pred = DepthMap::from_vec(4, 4, vec![1.0; 16]);
        let empty = Mesh::empty(MeshStats::default());
        assert_eq!(correct_by_vertex_residual(&mut pred, &empty), 0);
        assert_eq!(pred.data, vec![1.0; 16]);
    }
}
