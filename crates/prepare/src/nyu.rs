//! NYUv2 as the paper used it: the sparse-to-dense HDF5 release, `ROOT/{train,val}/<scene>/<n>.h5`
//! (or `ROOT/nyudepthv2/{train,val}/...`), each file holding `rgb` (3 x H x W uint8) and `depth`
//! (H x W float, metres). The `val` folder is the official 654-frame test split. Frames have no
//! timestamps; training triplets come from consecutive files of one scene (sorted by number).
//!
//! Sequences are named `<split>_<scene>` (`train_basement_0001a`, `val_official`), so a scene name
//! used in both folders cannot collide. HDF5 decoding needs the system library and lives behind
//! this crate's `hdf5` feature; without it [`prepare_nyu`] says what to install.

use std::path::{Path, PathBuf};

#[cfg(feature = "hdf5")]
use structmdc_features::Split;

use crate::common::list_dir;
use crate::engine::PrepareReport;
use crate::error::{PrepareError, Result};
use crate::PrepareNyuConfig;

/// The size [`structmdc_features::Intrinsics::NYU`] refers to; other sizes scale it.
pub const NYU_SIZE: [u32; 2] = [640, 480];

#[cfg_attr(not(feature = "hdf5"), allow(dead_code))]
struct NyuFile {
    path: PathBuf,
}

/// The `train` and `val` folders under `root` (accepting `root/nyudepthv2/`).
#[cfg_attr(not(feature = "hdf5"), allow(dead_code))]
fn split_dirs(root: &Path) -> Result<(PathBuf, PathBuf)> {
    for base in [root.to_path_buf(), root.join("nyudepthv2")] {
        let (t, v) = (base.join("train"), base.join("val"));
        if t.is_dir() || v.is_dir() {
            return Ok((t, v));
        }
    }
    Err(PrepareError::Dataset {
        root: root.to_path_buf(),
        message: "no train/ or val/ folder (nor nyudepthv2/train, nyudepthv2/val): not the sparse-to-dense NYUv2 release".into(),
    })
}

/// A scene's name and its files as `(number, path)`.
#[cfg_attr(not(feature = "hdf5"), allow(dead_code))]
type Scene = (String, Vec<(String, PathBuf)>);

/// Scenes of one split folder (sorted), each with its `.h5` files sorted by number.
#[cfg_attr(not(feature = "hdf5"), allow(dead_code))]
fn scenes(dir: &Path) -> Result<Vec<Scene>> {
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for scene in list_dir(dir)?.into_iter().filter(|p| p.is_dir()) {
        let Some(name) = scene.file_name().and_then(|s| s.to_str()).map(str::to_string) else { continue };
        let mut files: Vec<(String, PathBuf)> = list_dir(&scene)?
            .into_iter()
            .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("h5"))
            .filter_map(|p| Some((p.file_stem()?.to_str()?.to_string(), p.clone())))
            .collect();
        files.sort_by(|a, b| match (a.0.parse::<u64>(), b.0.parse::<u64>()) {
            (Ok(x), Ok(y)) => x.cmp(&y).then(a.0.cmp(&b.0)),
            _ => a.0.cmp(&b.0),
        });
        out.push((name, files));
    }
    Ok(out)
}

/// Prepares NYUv2 (sparse-to-dense HDF5) into the prepared layout: features detected in the
/// image with depth sampled from ground truth, as for VOID; K = `Intrinsics::NYU` (scaled when the
/// files are not 640x480).
///
/// Without this crate's `hdf5` feature it returns [`PrepareError::Hdf5Unavailable`], which says
/// what to install and which feature to enable.
pub fn prepare_nyu(cfg: &PrepareNyuConfig) -> Result<PrepareReport> {
    #[cfg(feature = "hdf5")]
    {
        imp::prepare(cfg)
    }
    #[cfg(not(feature = "hdf5"))]
    {
        let _ = cfg;
        Err(PrepareError::Hdf5Unavailable)
    }
}

/// Reads one sparse-to-dense NYUv2 file: the RGB image and the depth in metres (non-finite and
/// negative depths become 0, invalid).
#[cfg(feature = "hdf5")]
pub fn read_nyu_h5(path: &Path) -> Result<(structmdc_features::RgbImage, structmdc_features::DepthMap)> {
    imp::read_h5(path)
}

/// Writes a file in the sparse-to-dense NYUv2 format (`rgb` 3 x H x W uint8, `depth` H x W f32):
/// for tests and small fixtures.
#[cfg(feature = "hdf5")]
pub fn write_nyu_h5(path: &Path, rgb: &structmdc_features::RgbImage, depth: &structmdc_features::DepthMap) -> Result<()> {
    imp::write_h5(path, rgb, depth)
}

#[cfg(feature = "hdf5")]
mod imp {
    use std::time::Instant;

    use serde::Serialize;
    use structmdc_detect::extract_features;
    use structmdc_features::{DepthMap, Intrinsics, RgbImage};

    use super::*;
    use crate::common::{run_and_finish, RunSpec};
    use crate::engine::{validate_common, FrameDone, Job, StageSeconds, TripletRule};
    use crate::error::FrameError;
    use crate::frame::{cdt_sketch, write_frame, FrameOut, Maps, Source};

    #[derive(Serialize)]
    struct Hashed<'a> {
        dataset: &'static str,
        version: &'static str,
        root: &'a Path,
        detect: &'a structmdc_detect::DetectConfig,
        mesh: &'a structmdc_mesh::MeshConfig,
        mode: crate::FillMode,
        layout: u32,
    }

    fn h5err(path: &Path, e: impl std::fmt::Display) -> PrepareError {
        PrepareError::Hdf5 { path: path.to_path_buf(), message: e.to_string() }
    }

    pub(super) fn read_h5(path: &Path) -> Result<(RgbImage, DepthMap)> {
        let file = hdf5::File::open(path).map_err(|e| h5err(path, format!("cannot open as HDF5: {e}")))?;
        let rgb = file.dataset("rgb").map_err(|e| h5err(path, format!("no dataset `rgb`: {e}")))?;
        let depth = file.dataset("depth").map_err(|e| h5err(path, format!("no dataset `depth`: {e}")))?;
        let (rs, ds) = (rgb.shape(), depth.shape());
        if rs.len() != 3 || rs[0] != 3 || ds.len() != 2 || ds[0] != rs[1] || ds[1] != rs[2] || ds[0] == 0 || ds[1] == 0 {
            return Err(h5err(path, format!("expected rgb 3xHxW and depth HxW, found rgb {rs:?} and depth {ds:?}")));
        }
        let (h, w) = (ds[0], ds[1]);
        let planes: Vec<u8> = rgb.read_raw().map_err(|e| h5err(path, format!("cannot read `rgb` as uint8: {e}")))?;
        let z: Vec<f32> = depth.read_raw().map_err(|e| h5err(path, format!("cannot read `depth` as float: {e}")))?;
        let n = w * h;
        // Channel-first planes to interleaved RGB.
        let mut px = Vec::with_capacity(3 * n);
        for i in 0..n {
            px.extend_from_slice(&[planes[i], planes[n + i], planes[2 * n + i]]);
        }
        let img = RgbImage::from_raw(w as u32, h as u32, px).ok_or_else(|| h5err(path, "rgb buffer size mismatch"))?;
        let data = z.into_iter().map(|d| if d.is_finite() && d > 0.0 { d } else { 0.0 }).collect();
        Ok((img, DepthMap::from_vec(w as u32, h as u32, data)))
    }

    pub(super) fn write_h5(path: &Path, rgb: &RgbImage, depth: &DepthMap) -> Result<()> {
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        if (depth.width as usize, depth.height as usize) != (w, h) {
            return Err(h5err(path, "rgb and depth sizes differ"));
        }
        let n = w * h;
        let mut planes = vec![0u8; 3 * n];
        for (i, p) in rgb.pixels().enumerate() {
            for c in 0..3 {
                planes[c * n + i] = p.0[c];
            }
        }
        let file = hdf5::File::create(path).map_err(|e| h5err(path, e))?;
        file.new_dataset::<u8>().shape([3, h, w]).create("rgb").and_then(|d| d.write_raw(&planes)).map_err(|e| h5err(path, e))?;
        file.new_dataset::<f32>().shape([h, w]).create("depth").and_then(|d| d.write_raw(&depth.data)).map_err(|e| h5err(path, e))?;
        Ok(())
    }

    pub(super) fn prepare(cfg: &PrepareNyuConfig) -> Result<PrepareReport> {
        let started = Instant::now();
        cfg.detect.validate().map_err(|e| PrepareError::Config(e.to_string()))?;
        cfg.mesh.validate().map_err(|e| PrepareError::Config(e.to_string()))?;
        validate_common(&cfg.out, cfg.offset, &cfg.root)?;
        let (train_dir, val_dir) = split_dirs(&cfg.root)?;
        let mut jobs = Vec::new();
        let mut files = Vec::new();
        for (split, dir) in [(Split::Train, &train_dir), (Split::Test, &val_dir)] {
            let prefix = if split == Split::Train { "train" } else { "val" };
            let mut n = 0usize;
            for (scene, list) in scenes(dir)? {
                for (ts, path) in list {
                    if cfg.run.limit.is_some_and(|l| n >= l) {
                        break;
                    }
                    n += 1;
                    jobs.push(Job::new(format!("{prefix}_{scene}"), ts, split, files.len()).with_inputs(vec![path.clone()]));
                    files.push(NyuFile { path });
                }
            }
        }
        if jobs.is_empty() {
            return Err(PrepareError::Dataset { root: cfg.root.clone(), message: "no .h5 files under train/ or val/".into() });
        }
        let hashed = Hashed {
            dataset: "nyu",
            version: env!("CARGO_PKG_VERSION"),
            root: &cfg.root,
            detect: &cfg.detect,
            mesh: &cfg.mesh,
            mode: cfg.mode,
            layout: crate::engine::LAYOUT,
        };
        let spec = RunSpec {
            dataset: "nyu",
            out: &cfg.out,
            run: &cfg.run,
            triplets: TripletRule::Sliding(cfg.offset),
            budget: cfg.detect.budget,
            release_mesh: false,
            started,
        };
        run_and_finish(spec, cfg, &hashed, &jobs, |job| prepare_frame(cfg, job, &files[job.index]))
    }

    fn prepare_frame(cfg: &PrepareNyuConfig, job: &Job, f: &NyuFile) -> std::result::Result<FrameDone, FrameError> {
        let mut sec = StageSeconds::default();
        let t = Instant::now();
        let (rgb, gt) = read_h5(&f.path).map_err(|e| FrameError::new(&f.path, e))?;
        let (w, h) = rgb.dimensions();
        let k = Intrinsics::NYU.scaled(f64::from(w) / f64::from(NYU_SIZE[0]), f64::from(h) / f64::from(NYU_SIZE[1]));
        sec.read = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (features, stats) = extract_features(&rgb, &gt, &k, &cfg.detect).map_err(|e| FrameError::about(&f.path, e))?;
        sec.detect = t.elapsed().as_secs_f64();
        let (input, sketch) = cdt_sketch(&features, &cfg.detect.budget, &cfg.mesh, cfg.mode, &f.path, &mut sec)?;
        let out = FrameOut {
            sequence: &job.sequence,
            timestamp: &job.timestamp,
            image: Source::Data(&rgb),
            ground_truth: Source::Data(&gt),
            intrinsics: Source::Data(&k),
            pose: None,
            features: &features,
            input: &input,
            maps: Maps::Sketch(&sketch),
        };
        write_frame(&cfg.out, &out, cfg.run.hard_link, Some(stats), sec)
    }
}
