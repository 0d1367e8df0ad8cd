//! Plain-text files of the VOID layout: `K.txt` (3x3 intrinsics) and `absolute_pose/<ts>.txt`
//! (camera-to-world, 4x4 or 3x4), whitespace-separated numbers, one matrix row a line, as
//! numpy's `savetxt` writes them.

use std::io::Write;
use std::path::Path;

use glam::{DMat3, DMat4, DVec4};

use crate::{atomic_write, FeaturesError, Intrinsics, Pose, Result};

/// Largest deviation of `R^T R` from the identity (per entry) a pose's rotation may have.
/// Loose enough for poses stored in float32 or with 7 decimals, tight enough to catch a scaled,
/// sheared or transposed-translation matrix.
pub const POSE_ORTHONORMAL_TOLERANCE: f64 = 1e-3;

pub(crate) fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| FeaturesError::io(path, e))
}

/// Parses the numeric rows of a matrix file: blank lines and `#` comments are skipped, numbers
/// are separated by whitespace or commas. Returns `(1-based line number, row)`.
fn parse_rows(path: &Path, text: &str) -> Result<Vec<(usize, Vec<f64>)>> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("");
        let mut row = Vec::new();
        for tok in line.split(|c: char| c.is_whitespace() || c == ',').filter(|t| !t.is_empty()) {
            let v: f64 = tok.parse().map_err(|_| FeaturesError::Parse {
                path: path.to_path_buf(),
                line: i + 1,
                message: format!("`{tok}` is not a number"),
            })?;
            row.push(v);
        }
        if !row.is_empty() {
            rows.push((i + 1, row));
        }
    }
    Ok(rows)
}

fn check_shape(path: &Path, rows: &[(usize, Vec<f64>)], ncols: usize, nrows: &[usize], what: &str) -> Result<()> {
    if !nrows.contains(&rows.len()) {
        let want: Vec<String> = nrows.iter().map(|r| format!("{r}x{ncols}")).collect();
        return Err(FeaturesError::invalid(path, format!("{what}: expected a {} matrix, found {} rows", want.join(" or "), rows.len())));
    }
    for (line, row) in rows {
        if row.len() != ncols {
            return Err(FeaturesError::Parse {
                path: path.to_path_buf(),
                line: *line,
                message: format!("{what}: expected {ncols} numbers in a row, found {}", row.len()),
            });
        }
    }
    for (r, (_, row)) in rows.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            if !v.is_finite() {
                return Err(FeaturesError::NonFinite { path: path.to_path_buf(), what: format!("{what}[{r}][{c}] = {v}") });
            }
        }
    }
    Ok(())
}

fn fmt_row(w: &mut impl Write, row: &[f64]) -> std::io::Result<()> {
    // Rust's `{}` for f64 is the shortest exact round trip, and numpy's loadtxt parses it.
    let s: Vec<String> = row.iter().map(|v| format!("{v}")).collect();
    writeln!(w, "{}", s.join(" "))
}

/// Reads a VOID `K.txt`: 3x3, last row `0 0 1`, finite, `fx, fy > 0` and zero skew (our
/// [`Intrinsics`] has no skew term, so a non-zero one would be silently lost).
pub fn read_intrinsics(path: impl AsRef<Path>) -> Result<Intrinsics> {
    let path = path.as_ref();
    let rows = parse_rows(path, &read_text(path)?)?;
    check_shape(path, &rows, 3, &[3], "K")?;
    let k: Vec<&Vec<f64>> = rows.iter().map(|(_, r)| r).collect();
    let last_ok = k[2][0].abs() < 1e-9 && k[2][1].abs() < 1e-9 && (k[2][2] - 1.0).abs() < 1e-9;
    if !last_ok {
        return Err(FeaturesError::invalid(path, format!("K: last row must be `0 0 1`, found {:?}", k[2])));
    }
    if k[0][0] <= 0.0 || k[1][1] <= 0.0 {
        return Err(FeaturesError::invalid(path, format!("K: fx = {} and fy = {} must be > 0", k[0][0], k[1][1])));
    }
    let tol = 1e-9 * k[0][0].max(k[1][1]);
    if k[0][1].abs() > tol || k[1][0].abs() > tol {
        return Err(FeaturesError::invalid(path, format!("K: skew entries K[0][1] = {} and K[1][0] = {} must be 0", k[0][1], k[1][0])));
    }
    Ok(Intrinsics { fx: k[0][0], fy: k[1][1], cx: k[0][2], cy: k[1][2] })
}

/// Writes a VOID `K.txt` (3x3).
pub fn write_intrinsics(path: impl AsRef<Path>, k: &Intrinsics) -> Result<()> {
    let path = path.as_ref();
    for (name, v) in [("fx", k.fx), ("fy", k.fy), ("cx", k.cx), ("cy", k.cy)] {
        if !v.is_finite() {
            return Err(FeaturesError::NonFinite { path: path.to_path_buf(), what: format!("K {name} = {v}") });
        }
    }
    atomic_write(path, |w| {
        fmt_row(w, &[k.fx, 0.0, k.cx])?;
        fmt_row(w, &[0.0, k.fy, k.cy])?;
        fmt_row(w, &[0.0, 0.0, 1.0])
    })
}

/// Checks a camera-to-world matrix: finite, bottom row `0 0 0 1`, rotation orthonormal within
/// [`POSE_ORTHONORMAL_TOLERANCE`] with determinant +1 (a reflection is not a camera pose).
pub fn validate_pose(path: &Path, m: &DMat4) -> Result<()> {
    for c in 0..4 {
        for r in 0..4 {
            let v = m.col(c)[r];
            if !v.is_finite() {
                return Err(FeaturesError::NonFinite { path: path.to_path_buf(), what: format!("pose[{r}][{c}] = {v}") });
            }
        }
    }
    let bottom = m.row(3);
    if (bottom - DVec4::new(0.0, 0.0, 0.0, 1.0)).abs().max_element() > 1e-9 {
        return Err(FeaturesError::invalid(path, format!("pose: last row must be `0 0 0 1`, found {bottom:?}")));
    }
    let r = DMat3::from_mat4(*m);
    let rtr = r.transpose() * r;
    let dev = (0..3).map(|c| (rtr.col(c) - DMat3::IDENTITY.col(c)).abs().max_element()).fold(0.0, f64::max);
    if dev > POSE_ORTHONORMAL_TOLERANCE {
        return Err(FeaturesError::invalid(
            path,
            format!("pose: rotation is not orthonormal (max |R^T R - I| = {dev:.3e} > {POSE_ORTHONORMAL_TOLERANCE:e})"),
        ));
    }
    if r.determinant() < 0.0 {
        return Err(FeaturesError::invalid(path, "pose: rotation has determinant -1 (a reflection)"));
    }
    Ok(())
}

/// Reads a VOID `absolute_pose` file: camera-to-world, 4 rows (last `0 0 0 1`) or 3 rows of 4
/// numbers, checked by [`validate_pose`].
pub fn read_pose(path: impl AsRef<Path>) -> Result<Pose> {
    let path = path.as_ref();
    let rows = parse_rows(path, &read_text(path)?)?;
    check_shape(path, &rows, 4, &[3, 4], "pose")?;
    let row =
        |i: usize| -> DVec4 { rows.get(i).map(|(_, r)| DVec4::new(r[0], r[1], r[2], r[3])).unwrap_or(DVec4::new(0.0, 0.0, 0.0, 1.0)) };
    let m = DMat4::from_cols_array_2d(&[row(0).to_array(), row(1).to_array(), row(2).to_array(), row(3).to_array()]).transpose();
    validate_pose(path, &m)?;
    Ok(Pose::new(m))
}

/// Writes a pose as a 4x4 camera-to-world matrix, one row a line (validated first).
pub fn write_pose(path: impl AsRef<Path>, pose: &Pose) -> Result<()> {
    let path = path.as_ref();
    let m = pose.camera_to_world;
    validate_pose(path, &m)?;
    atomic_write(path, |w| (0..4).try_for_each(|r| fmt_row(w, &m.row(r).to_array())))
}

/// Writes a pose as 3x4 (the bottom row omitted).
pub fn write_pose_3x4(path: impl AsRef<Path>, pose: &Pose) -> Result<()> {
    let path = path.as_ref();
    let m = pose.camera_to_world;
    validate_pose(path, &m)?;
    atomic_write(path, |w| (0..3).try_for_each(|r| fmt_row(w, &m.row(r).to_array())))
}
