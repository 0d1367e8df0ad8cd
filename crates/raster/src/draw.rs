//! The structural-sketch preview: the image dimmed, mesh edges, line and point features.

use structmdc_features::{FrameFeatures, RgbImage};
use structmdc_mesh::{classify_point, prepare_line, Mesh, MeshConfig};

use crate::raster::pixel_of;
use crate::sparse::draw_line_pixels;

const EDGE: [u8; 3] = [0, 255, 255];
const LINE: [u8; 3] = [255, 0, 0];
const POINT: [u8; 3] = [0, 255, 0];

/// The image dimmed to 60% with the mesh edges drawn over it in cyan (1 px), line features in
/// red and point features as green 3x3 dots. Features that the mesh would reject are not drawn.
pub fn draw_preview(image: &RgbImage, mesh: &Mesh, features: &FrameFeatures) -> RgbImage {
    let (w, h) = image.dimensions();
    let mut out = image.clone();
    for p in out.pixels_mut() {
        p.0 = p.0.map(|c| (c as u16 * 3 / 5) as u8);
    }
    let plot = |out: &mut RgbImage, x: u32, y: u32, c: [u8; 3]| {
        if x < w && y < h {
            out.get_pixel_mut(x, y).0 = c;
        }
    };
    // Depth is irrelevant here; 1.0 keeps the line drawer happy.
    let seg = |out: &mut RgbImage, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: [u8; 3]| {
        draw_line_pixels(x0, y0, 1.0, x1, y1, 1.0, w, h, |x, y, _| plot(out, x, y, c));
    };
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if let (Some(a), Some(b)) = (mesh.vertices.get(a as usize), mesh.vertices.get(b as usize)) {
                seg(&mut out, (a.x, a.y), (b.x, b.y), EDGE);
            }
        }
    }
    let cfg = MeshConfig::default();
    for l in &features.lines {
        if let Ok((l, _)) = prepare_line(l, features.width, features.height, &cfg) {
            seg(&mut out, (l.x_s, l.y_s), (l.x_e, l.y_e), LINE);
        }
    }
    for p in &features.points {
        if classify_point(p, features.width, features.height, &cfg).is_err() {
            continue;
        }
        if let Some((x, y)) = pixel_of(p.x, p.y, w, h) {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (px, py) = (x as i64 + dx, y as i64 + dy);
                    if px >= 0 && py >= 0 {
                        plot(&mut out, px as u32, py as u32, POINT);
                    }
                }
            }
        }
    }
    out
}
