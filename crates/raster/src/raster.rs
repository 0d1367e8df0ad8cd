//! Scan conversion of the mesh into mesh depth, and the locate-per-pixel reference.

use serde::{Deserialize, Serialize};
use spade::{PositionInTriangulation, Triangulation};
use structmdc_features::{DepthMap, Mask};
use structmdc_mesh::{Cdt, Mesh};

use crate::sparse::draw_line_pixels;

/// How depth is interpolated inside a triangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FillMode {
    /// `1/z` barycentric in the image, then inverted: exact for planar 3D facets (pinhole camera).
    #[default]
    Plane,
    /// `z` linear in pixels (the authors' `griddata`): not exact on slanted planes.
    ImageLinear,
}

/// Rasterisation options.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct RasterOptions {
    pub mode: FillMode,
    /// Write feature pixels (mesh vertices, and constraint edges drawn 8-connected with depth
    /// along the line) over the fill, nearest first where they overlap, as the reference does.
    pub overlay_features: bool,
    /// Own the mesh's outer boundary edges (edges of one triangle only), so pixel centres on the
    /// hull are filled, as a closed-hull `griddata` or the locate reference fills them. Off, the
    /// pure top-left rule leaves the right/bottom hull boundary out (e.g. the last row and column
    /// of a mesh spanning the image corners). Interior edges follow the top-left rule either way.
    pub inclusive_hull: bool,
}

impl Default for RasterOptions {
    fn default() -> Self {
        Self { mode: FillMode::Plane, overlay_features: true, inclusive_hull: true }
    }
}

/// Mesh depth `z_m` (metres, 0 outside the mesh) and its mask (`depth > 0`, always).
#[derive(Debug, Clone, PartialEq)]
pub struct MeshDepth {
    pub depth: DepthMap,
    pub mask: Mask,
}

impl MeshDepth {
    fn from_depth(depth: DepthMap) -> Self {
        let mask = Mask::from_depth(&depth);
        Self { depth, mask }
    }
}

/// [`rasterize_with`] with feature overlay on.
pub fn rasterize(mesh: &Mesh, width: u32, height: u32, mode: FillMode) -> MeshDepth {
    rasterize_with(mesh, width, height, &RasterOptions { mode, ..Default::default() })
}

/// Owned-edge test of the top-left rule, for an edge direction `d` with the interior on its left
/// (`cross(d, p - a) > 0`). It is the rule "p is inside iff p + (e^2, e) is", for an infinitesimal
/// e: one symbolic perturbation for all edges, so pixels on shared edges *and* shared vertices are
/// covered exactly once.
#[inline]
fn owned(dx: f64, dy: f64) -> bool {
    dx > 0.0 || (dx == 0.0 && dy < 0.0)
}

struct Edge {
    // Canonical origin (the lower vertex index) and direction.
    ox: f64,
    oy: f64,
    dx: f64,
    dy: f64,
    // Sign turning the canonical edge function into this triangle's (interior > 0).
    sign: f64,
    owned: bool,
}

impl Edge {
    // The canonical edge function `dx (py - oy) - dy (px - ox)` is bit-identical for both
    // triangles sharing the edge; `sign` only flips it.
    /// The row term `dx (py - oy)` of the canonical edge function.
    #[inline(always)]
    fn row(&self, py: f64) -> f64 {
        self.dx * (py - self.oy)
    }
    /// The exact inside test, given the row term: same operations as the canonical edge function.
    #[inline(always)]
    fn inside_row(&self, row: f64, px: f64) -> bool {
        let e = self.sign * (row - self.dy * (px - self.ox));
        e > 0.0 || (e == 0.0 && self.owned)
    }
}

/// Scan-converts every triangle of `mesh` into a `width` x `height` depth map.
///
/// Pixel centres are at integer coordinates. Coverage follows a top-left rule, so a pixel on an
/// edge or vertex shared by triangles is filled by exactly one of them (with
/// [`RasterOptions::inclusive_hull`], pixels on the outer boundary are filled too; a pixel exactly
/// on a hull vertex may then be written by two triangles, with the same vertex depth). Triangles with out-of-range indices or
/// non-finite vertices are skipped; depth is clamped to the triangle's vertex range, so the
/// output is finite and `>= 0` for any input, and `mask == (depth > 0)`.
pub fn rasterize_with(mesh: &Mesh, width: u32, height: u32, opts: &RasterOptions) -> MeshDepth {
    let mut depth = DepthMap::zeros(width, height);
    if width == 0 || height == 0 {
        return MeshDepth::from_depth(depth);
    }
    let w = width as usize;
    let nv = mesh.vertices.len();
    // Edge use counts: an edge of one triangle only is on the hull.
    let mut uses: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
    if opts.inclusive_hull {
        for t in &mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *uses.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
    }
    let valid_z = |z: f64| z.is_finite() && z > 0.0 && (z as f32).is_finite() && z as f32 > 0.0;
    for tri in &mesh.triangles {
        if tri.iter().any(|&i| i as usize >= nv) {
            continue;
        }
        let v = tri.map(|i| mesh.vertices[i as usize]);
        if v.iter().any(|p| !p.x.is_finite() || !p.y.is_finite() || !valid_z(p.z)) {
            continue;
        }
        let area2 = (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[1].y - v[0].y) * (v[2].x - v[0].x);
        if !(area2 != 0.0) || !area2.is_finite() {
            continue;
        }
        let orient = area2.signum();
        // Edge k runs from vertex k+1 to k+2 (opposite vertex k); with orient > 0 the interior is
        // on its left.
        let edges: [Edge; 3] = std::array::from_fn(|k| {
            let (a, b) = ((k + 1) % 3, (k + 2) % 3);
            let (lo, hi, s) = if tri[a] <= tri[b] { (a, b, 1.0) } else { (b, a, -1.0) };
            let (dx, dy) = (v[hi].x - v[lo].x, v[hi].y - v[lo].y);
            let sign = s * orient;
            let hull = opts.inclusive_hull && uses.get(&(tri[lo], tri[hi])) == Some(&1);
            Edge { ox: v[lo].x, oy: v[lo].y, dx, dy, sign, owned: hull || owned(sign * dx, sign * dy) }
        });
        // Attribute q (1/z or z) as an affine function of the pixel, clamped to the vertex range.
        let q = v.map(|p| match opts.mode {
            FillMode::Plane => 1.0 / p.z,
            FillMode::ImageLinear => p.z,
        });
        let (qmin, qmax) = (q[0].min(q[1]).min(q[2]), q[0].max(q[1]).max(q[2]));
        let ga = ((q[1] - q[0]) * (v[2].y - v[0].y) - (q[2] - q[0]) * (v[1].y - v[0].y)) / area2;
        let gb = ((q[2] - q[0]) * (v[1].x - v[0].x) - (q[1] - q[0]) * (v[2].x - v[0].x)) / area2;
        let (x0, y0, q0) = (v[0].x, v[0].y, q[0]);

        let (minx, maxx) = (v[0].x.min(v[1].x).min(v[2].x), v[0].x.max(v[1].x).max(v[2].x));
        let (miny, maxy) = (v[0].y.min(v[1].y).min(v[2].y), v[0].y.max(v[1].y).max(v[2].y));
        let ylo = miny.ceil().max(0.0);
        let yhi = maxy.floor().min(height as f64 - 1.0);
        let bx_lo = minx.ceil().max(0.0);
        let bx_hi = maxx.floor().min(width as f64 - 1.0);
        if ylo > yhi || bx_lo > bx_hi {
            continue;
        }
        for yi in ylo as u32..=yhi as u32 {
            let py = yi as f64;
            // Conservative span of the row inside the triangle; the exact test decides.
            let mut xl = f64::INFINITY;
            let mut xr = f64::NEG_INFINITY;
            for k in 0..3 {
                let (a, b) = (v[(k + 1) % 3], v[(k + 2) % 3]);
                if py < a.y.min(b.y) || py > a.y.max(b.y) {
                    continue;
                }
                if a.y == b.y {
                    xl = xl.min(a.x.min(b.x));
                    xr = xr.max(a.x.max(b.x));
                } else {
                    let x = a.x + (py - a.y) * (b.x - a.x) / (b.y - a.y);
                    xl = xl.min(x);
                    xr = xr.max(x);
                }
            }
            if !(xl <= xr) {
                continue;
            }
            let xs = (xl.floor() - 1.0).max(bx_lo);
            let xe = (xr.ceil() + 1.0).min(bx_hi);
            if xs > xe {
                continue;
            }
            let row = yi as usize * w;
            let qrow = q0 + gb * (py - y0);
            // Each edge's test is monotone along the row (the canonical edge function is monotone
            // in px even with rounding), so the covered pixels form one run: find its ends with
            // the exact test, then fill without testing.
            let rows = [edges[0].row(py), edges[1].row(py), edges[2].row(py)];
            let inside = |px: f64| rows.iter().zip(&edges).all(|(r, e)| e.inside_row(*r, px));
            let (mut a, mut b) = (xs as u32, xe as u32);
            while a <= b && !inside(a as f64) {
                a += 1;
            }
            while b > a && !inside(b as f64) {
                b -= 1;
            }
            if a > b || !inside(a as f64) {
                continue;
            }
            let out = &mut depth.data[row + a as usize..=row + b as usize];
            match opts.mode {
                FillMode::Plane => {
                    for (k, d) in out.iter_mut().enumerate() {
                        let qv = (qrow + ga * ((a as usize + k) as f64 - x0)).clamp(qmin, qmax);
                        *d = (1.0 / qv) as f32;
                    }
                }
                FillMode::ImageLinear => {
                    for (k, d) in out.iter_mut().enumerate() {
                        *d = (qrow + ga * ((a as usize + k) as f64 - x0)).clamp(qmin, qmax) as f32;
                    }
                }
            }
        }
    }
    if opts.overlay_features {
        overlay_features(mesh, &mut depth);
    }
    MeshDepth::from_depth(depth)
}

/// Writes mesh vertices and constraint edges (8-connected, depth along the edge) over the fill;
/// nearest wins where feature pixels overlap.
fn overlay_features(mesh: &Mesh, depth: &mut DepthMap) {
    let (width, height) = (depth.width, depth.height);
    let mut px: Vec<(usize, f32)> = Vec::with_capacity(mesh.vertices.len() + 16 * mesh.constraint_edges.len());
    let ok = |z: f64| z.is_finite() && z > 0.0 && z as f32 > 0.0 && (z as f32).is_finite();
    for v in &mesh.vertices {
        if !ok(v.z) {
            continue;
        }
        if let Some((x, y)) = pixel_of(v.x, v.y, width, height) {
            px.push((y as usize * width as usize + x as usize, v.z as f32));
        }
    }
    for e in &mesh.constraint_edges {
        let (Some(a), Some(b)) = (mesh.vertices.get(e[0] as usize), mesh.vertices.get(e[1] as usize)) else {
            continue;
        };
        if !ok(a.z) || !ok(b.z) {
            continue;
        }
        draw_line_pixels(a.x, a.y, a.z, b.x, b.y, b.z, width, height, |x, y, z| {
            px.push((y as usize * width as usize + x as usize, z as f32));
        });
    }
    // Nearest first per pixel, then keep the first of each pixel.
    px.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut last = usize::MAX;
    for (i, z) in px {
        if i != last && z > 0.0 && z.is_finite() {
            depth.data[i] = z;
        }
        last = i;
    }
}

/// The pixel containing `(x, y)` (centres at integers), if inside the image.
pub(crate) fn pixel_of(x: f64, y: f64, width: u32, height: u32) -> Option<(u32, u32)> {
    if !x.is_finite() || !y.is_finite() {
        return None;
    }
    let (rx, ry) = ((x + 0.5).floor(), (y + 0.5).floor());
    // Positions on the far image border (x = w - 0.5) belong to the last pixel.
    let rx = if rx == width as f64 && x <= width as f64 - 0.5 { rx - 1.0 } else { rx };
    let ry = if ry == height as f64 && y <= height as f64 - 0.5 { ry - 1.0 } else { ry };
    (rx >= 0.0 && ry >= 0.0 && rx < width as f64 && ry < height as f64).then_some((rx as u32, ry as u32))
}

/// Reference rasteriser: locates every pixel centre in the spade triangulation and interpolates
/// barycentrically in the face found (no feature overlay). Several times slower than
/// [`rasterize_with`]; kept as its test oracle and as the benchmark's baseline. Pixels exactly on
/// an edge take the edge's inner face, on a vertex the vertex depth.
pub fn rasterize_by_locate(cdt: &Cdt, width: u32, height: u32, mode: FillMode) -> MeshDepth {
    let mut depth = DepthMap::zeros(width, height);
    let interp = |tri: [(f64, f64, f64); 3], px: f64, py: f64| -> f64 {
        let [(x0, y0, z0), (x1, y1, z1), (x2, y2, z2)] = tri;
        let area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0);
        let l0 = ((x1 - px) * (y2 - py) - (y1 - py) * (x2 - px)) / area;
        let l1 = ((x2 - px) * (y0 - py) - (y2 - py) * (x0 - px)) / area;
        let l2 = 1.0 - l0 - l1;
        match mode {
            FillMode::Plane => 1.0 / (l0 / z0 + l1 / z1 + l2 / z2),
            FillMode::ImageLinear => l0 * z0 + l1 * z1 + l2 * z2,
        }
    };
    for yi in 0..height {
        for xi in 0..width {
            let (px, py) = (xi as f64, yi as f64);
            let face = match cdt.locate(spade::Point2::new(px, py)) {
                PositionInTriangulation::OnFace(f) => Some(cdt.face(f)),
                PositionInTriangulation::OnEdge(e) => {
                    let e = cdt.directed_edge(e);
                    e.face().as_inner().or_else(|| e.rev().face().as_inner())
                }
                PositionInTriangulation::OnVertex(v) => {
                    depth.set(xi, yi, cdt.vertex(v).data().z as f32);
                    None
                }
                _ => None,
            };
            if let Some(f) = face {
                let tri = f.vertices().map(|v| (v.position().x, v.position().y, v.data().z));
                let z = interp(tri, px, py);
                if z.is_finite() && z > 0.0 {
                    depth.set(xi, yi, z as f32);
                }
            }
        }
    }
    MeshDepth::from_depth(depth)
}
