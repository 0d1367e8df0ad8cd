//! What the three dataset modules (`void`, `nyu`, `plad`) share: sorted directory listings, the
//! image size probe, valid sparse-depth pixels as points, reading an RGB image at the run's size,
//! and the run's tail (configuration hash, frames in parallel, lists and manifest).

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use structmdc_features::{read_rgb, read_rgb_sized, DepthMap, FeatureBudget, Mask, PointFeature, RgbImage};

use crate::engine::{config_hash, finish, run_frames, Described, FrameDone, Job, PrepareReport, TripletRule};
use crate::error::{FrameError, PrepareError, Result};
use crate::RunOptions;

/// The entries of `dir`, sorted by path (unreadable entries left out).
pub(crate) fn list_dir(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| PrepareError::io(dir, e))?;
    let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    Ok(v)
}

/// The frame size of a run: the configured one, else that of the first of `images` whose header
/// reads (`None` when none does: each frame then keeps its own size).
pub(crate) fn probe_image_size<P: AsRef<Path>>(configured: Option<[u32; 2]>, images: impl IntoIterator<Item = P>) -> Option<[u32; 2]> {
    configured.or_else(|| images.into_iter().find_map(|p| image::image_dimensions(p.as_ref()).ok().map(|(w, h)| [w, h])))
}

/// An RGB image, required to be `size` when one is given.
pub(crate) fn read_rgb_at(path: &Path, size: Option<[u32; 2]>) -> std::result::Result<RgbImage, FrameError> {
    Ok(match size {
        Some([w, h]) => read_rgb_sized(path, w, h)?,
        None => read_rgb(path)?,
    })
}

/// `sparse` with the pixels that `validity` does not mark set to 0 (invalid).
pub(crate) fn masked_depth(mut sparse: DepthMap, validity: &Mask) -> DepthMap {
    for (z, &v) in sparse.data.iter_mut().zip(&validity.data) {
        if !v {
            *z = 0.0;
        }
    }
    sparse
}

/// The valid pixels of a sparse depth map (finite, positive depth) as points at the pixel
/// centres, in raster order.
pub(crate) fn depth_points(sparse: &DepthMap) -> Vec<PointFeature> {
    let mut pts = Vec::new();
    for y in 0..sparse.height {
        for x in 0..sparse.width {
            let z = sparse.get(x, y);
            if z > 0.0 && z.is_finite() {
                pts.push(PointFeature::new(f64::from(x), f64::from(y), f64::from(z)));
            }
        }
    }
    pts
}

/// The dataset-independent settings of a run's tail.
pub(crate) struct RunSpec<'a> {
    /// `void`, `void-authors`, `nyu` or `plad` (the manifest's `dataset`; the progress bar says
    /// `prepare-<dataset>`).
    pub dataset: &'static str,
    pub out: &'a Path,
    pub run: &'a RunOptions,
    pub triplets: TripletRule,
    pub budget: FeatureBudget,
    /// The prepared `mesh_depth/` is the release's own mesh ([`PrepareReport::release_mesh`]).
    pub release_mesh: bool,
    pub started: Instant,
}

/// The tail every dataset shares: hashes `hashed` (the output-relevant configuration), prepares
/// every job with `prepare` (in parallel, resuming), writes the lists and `manifest.json` (with
/// `config`, the whole configuration) and returns the report.
pub(crate) fn run_and_finish<C, H, F>(spec: RunSpec<'_>, config: &C, hashed: &H, jobs: &[Job], prepare: F) -> Result<PrepareReport>
where
    C: Serialize,
    H: Serialize,
    F: Fn(&Job) -> std::result::Result<FrameDone, FrameError> + Sync,
{
    let hash = config_hash(hashed);
    let label = format!("prepare-{}", spec.dataset);
    let outcome = run_frames(jobs, spec.out, &hash, spec.run, &label, prepare)?;
    let config = serde_json::to_value(config).unwrap_or_default();
    let described = Described { dataset: spec.dataset, config, budget: spec.budget, hash, release_mesh: spec.release_mesh };
    finish(described, spec.out, jobs, outcome, &spec.triplets, spec.started, spec.run.progress)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_points_are_the_valid_pixels_in_raster_order() {
        let mut d = DepthMap::zeros(3, 2);
        d.data = vec![0.0, 2.0, f32::NAN, 1.5, f32::INFINITY, -1.0];
        let p = depth_points(&d);
        assert_eq!(p, vec![PointFeature::new(1.0, 0.0, 2.0), PointFeature::new(0.0, 1.0, 1.5)]);
        let mut m = Mask::from_depth(&d);
        m.data[1] = false;
        assert_eq!(depth_points(&masked_depth(d, &m)), vec![PointFeature::new(0.0, 1.0, 1.5)]);
    }

    #[test]
    fn the_configured_size_wins_and_unreadable_images_are_passed_over() {
        let dir = tempfile::tempdir().unwrap();
        let img = dir.path().join("a.png");
        structmdc_features::write_rgb(&img, &RgbImage::new(5, 4)).unwrap();
        let missing = dir.path().join("missing.png");
        assert_eq!(probe_image_size(None, [&missing, &img]), Some([5, 4]));
        assert_eq!(probe_image_size(Some([8, 6]), [&img]), Some([8, 6]));
        assert_eq!(probe_image_size(None, [&missing]), None);
        assert_eq!(list_dir(dir.path()).unwrap(), vec![img]);
    }
}
