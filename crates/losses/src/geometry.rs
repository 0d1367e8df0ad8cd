//! Reprojection geometry: back-project the target frame with `K^-1` and the predicted depth,
//! move the points into the source camera with the relative pose, project them with `K`, and
//! sample the source image there.
//!
//! Pixel convention (the one the features crate and the rasteriser use): pixel `(u, v)` has its
//! centre at the integer coordinates `x = u`, `y = v`; `K` maps a camera point to those
//! coordinates. Sampling uses libtorch's `grid_sampler` with `align_corners = true` and the grid
//! normalised as `2 x / (W - 1) - 1`, which puts the grid's `-1` and `+1` exactly on the centres
//! of the first and last pixels, so a projected coordinate `x = 3.0` reads pixel column 3 with
//! no half-pixel shift. Out-of-image samples use border padding (the nearest edge pixel), as in
//! KBNet; `valid` marks where that happened.

use tch::{Kind, Tensor};

use crate::error::{check_bchw, check_like, check_shape, Result};

/// Smallest camera-frame z (metres) treated as in front of the camera. The perspective division
/// divides by `max(z, MIN_PROJECTION_DEPTH)`, so points at or behind the camera give finite
/// (if meaningless) coordinates and finite gradients; `warp` marks them invalid.
pub const MIN_PROJECTION_DEPTH: f64 = 1e-3;

/// Homogeneous pixel coordinates `[1, 3, H*W]`: rows x, y, 1 with pixel centres at integers,
/// row-major (index `v * W + u`).
pub fn pixel_grid(height: i64, width: i64, kind: Kind, device: tch::Device) -> Tensor {
    let opts = (kind, device);
    let xs = Tensor::arange(width, opts).view([1, width]).expand([height, width], false);
    let ys = Tensor::arange(height, opts).view([height, 1]).expand([height, width], false);
    let ones = Tensor::ones([height, width], opts);
    Tensor::stack(&[xs, ys, ones], 0).view([1, 3, height * width])
}

/// Calibrated back-projection: camera-frame points `[B, 3, H, W]` (metres) of every pixel,
/// `z(x) K^-1 [x, y, 1]^T`, from a depth map `[B, 1, H, W]` (z-depth, metres) and `K^-1`
/// `[B, 3, 3]`.
pub fn backproject(depth: &Tensor, k_inv: &Tensor) -> Result<Tensor> {
    let (b, h, w) = check_bchw(depth, "depth", 1)?;
    check_shape(k_inv, "k_inv", &[b, 3, 3])?;
    check_like(k_inv, "k_inv", depth)?;
    let rays = k_inv.matmul(&pixel_grid(h, w, depth.kind(), depth.device()));
    Ok((rays * depth.reshape([b, 1, h * w])).view([b, 3, h, w]))
}

/// Pinhole projection of camera-frame points `[B, 3, H, W]` with `K` `[B, 3, 3]`: pixel
/// coordinates `[B, 2, H, W]` (channel 0 = x, 1 = y; pixel centres at integers). The division
/// uses `max(z, MIN_PROJECTION_DEPTH)`; check `z` yourself (as `warp` does) before trusting a
/// coordinate.
pub fn project(points: &Tensor, k: &Tensor) -> Result<Tensor> {
    let (b, h, w) = check_bchw(points, "points", 3)?;
    check_shape(k, "k", &[b, 3, 3])?;
    check_like(k, "k", points)?;
    let q = k.matmul(&points.reshape([b, 3, h * w]));
    let z = q.narrow(1, 2, 1).clamp_min(MIN_PROJECTION_DEPTH);
    Ok((q.narrow(1, 0, 2) / z).view([b, 2, h, w]))
}

/// Rigid transform of points `[B, 3, H, W]` by poses `[B, 4, 4]`: `R p + t`.
pub fn transform_points(points: &Tensor, pose: &Tensor) -> Result<Tensor> {
    let (b, h, w) = check_bchw(points, "points", 3)?;
    check_shape(pose, "pose", &[b, 4, 4])?;
    check_like(pose, "pose", points)?;
    let top = pose.narrow(1, 0, 3);
    let rotation = top.narrow(2, 0, 3);
    let translation = top.narrow(2, 3, 1);
    Ok((rotation.matmul(&points.reshape([b, 3, h * w])) + translation).view([b, 3, h, w]))
}

/// Bilinear sampling of `image` `[B, C, H, W]` at pixel coordinates `xy` `[B, 2, H', W']`
/// (pixel centres at integers), border padding. Returns `[B, C, H', W']`.
pub fn sample_bilinear(image: &Tensor, xy: &Tensor) -> Result<Tensor> {
    let size = image.size();
    let (b, _, h, w) = match size.as_slice() {
        &[b, c, h, w] if c >= 1 && h >= 2 && w >= 2 => (b, c, h, w),
        _ => return Err(crate::LossError::Shape { name: "image", expected: "[B,C,H,W] with H,W >= 2".into(), got: size }),
    };
    let (bx, _, _) = check_bchw(xy, "xy", 2)?;
    if bx != b {
        return Err(crate::LossError::Shape { name: "xy", expected: format!("[{b},2,H,W]"), got: xy.size() });
    }
    check_like(xy, "xy", image)?;
    // align_corners = true: normalised -1 / +1 are the centres of pixels 0 and W-1.
    let gx = xy.select(1, 0) * (2.0 / (w - 1) as f64) - 1.0;
    let gy = xy.select(1, 1) * (2.0 / (h - 1) as f64) - 1.0;
    let grid = Tensor::stack(&[gx, gy], -1);
    // libtorch's border padding turns a NaN coordinate into an out-of-bounds read (a crash, not
    // an error): sample there at the centre and give NaN, so a diverged pose reaches the loss as
    // a non-finite value the trainer refuses.
    let grid_nan = grid.isnan();
    let nan = grid_nan.any_dim(-1, false).unsqueeze(1);
    let sampled = image.grid_sampler(&grid.masked_fill(&grid_nan, 0.0), 0, 1, true);
    Ok(sampled.masked_fill(&nan, f64::NAN))
}

/// Reconstructs the target frame from a source frame: `I_{t'->t}(x) = I_{t'}(pi(K, T p(x)))`
/// with `p(x) = z(x) K^-1 [x, y, 1]^T`.
///
/// - `source_image` `[B, C, H, W]` (the neighbour frame t' = t-k or t+k),
/// - `target_depth` `[B, 1, H, W]` (predicted z-depth of frame t, metres),
/// - `pose_target_to_source` `[B, 4, 4]` (takes points of the target camera frame to the
///   source camera frame),
/// - `k` `[B, 3, 3]` (the same pinhole intrinsics for both frames; only fx, s, cx, fy, cy are
///   read: `structmdc_models::pinhole_inverse`).
///
/// Returns `(warped [B, C, H, W], valid [B, 1, H, W])`, where `valid` is 1 where the point lies
/// in front of the source camera (`z > MIN_PROJECTION_DEPTH`) and projects inside the image,
/// i.e. `0 <= x <= W-1`, `0 <= y <= H-1` (the span of pixel centres, where bilinear sampling
/// needs no padding), and 0 elsewhere. `valid` carries no gradient.
pub fn warp(source_image: &Tensor, target_depth: &Tensor, pose_target_to_source: &Tensor, k: &Tensor) -> Result<(Tensor, Tensor)> {
    let (b, h, w) = check_bchw(target_depth, "target_depth", 1)?;
    let image_size = source_image.size();
    match image_size.as_slice() {
        &[bi, c, hi, wi] if bi == b && c >= 1 && hi == h && wi == w => {}
        _ => return Err(crate::LossError::Shape { name: "source_image", expected: format!("[{b},C,{h},{w}]"), got: image_size }),
    }
    check_like(source_image, "source_image", target_depth)?;
    check_shape(k, "k", &[b, 3, 3])?;
    check_like(k, "k", target_depth)?;
    check_shape(pose_target_to_source, "pose_target_to_source", &[b, 4, 4])?;
    check_like(pose_target_to_source, "pose_target_to_source", target_depth)?;

    // Closed-form K^-1 on the device: `inverse` would check its factorisation on the host.
    let points = backproject(target_depth, &structmdc_models::pinhole_inverse(k))?;
    let moved = transform_points(&points, pose_target_to_source)?;
    let xy = project(&moved, k)?;
    let warped = sample_bilinear(source_image, &xy)?;

    let valid = tch::no_grad(|| {
        let z = moved.narrow(1, 2, 1);
        let x = xy.narrow(1, 0, 1);
        let y = xy.narrow(1, 1, 1);
        z.gt(MIN_PROJECTION_DEPTH)
            .logical_and(&x.ge(0.0))
            .logical_and(&x.le((w - 1) as f64))
            .logical_and(&y.ge(0.0))
            .logical_and(&y.le((h - 1) as f64))
            .to_kind(target_depth.kind())
    });
    Ok((warped, valid))
}
