//! VOID (the release, or `structmdc-synth` output in its layout): frames from the list files.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;
use structmdc_detect::{detect_features, extract_features, sample_depth};
use structmdc_features::{
    read_depth_png_sized, read_intrinsics, read_pose, read_validity_png_sized, BadVoidEntry, DepthMap, Mask, PointFeature, Split,
    UndistortMap, VoidDataset, VoidSample,
};

use crate::common::{depth_points, masked_depth, probe_image_size, read_rgb_at, run_and_finish, RunSpec};
use crate::engine::{validate_common, FrameDone, Job, PrepareReport, StageSeconds, TripletRule};
use crate::error::{FrameError, PrepareError, Result};
use crate::frame::{cdt_sketch, spread_order, write_frame, FrameOut, Maps, Source};
use crate::{PointSource, PrepareVoidConfig, Undistort};

/// The part of the configuration the outputs depend on (not `out`, `offset`, threads, limit or
/// progress): its hash stamps every frame.
#[derive(Serialize)]
struct Hashed<'a> {
    dataset: &'static str,
    version: &'static str,
    root: &'a Path,
    density: u32,
    points: PointSource,
    image_size: Option<[u32; 2]>,
    detect: &'a structmdc_detect::DetectConfig,
    mesh: &'a structmdc_mesh::MeshConfig,
    mode: crate::FillMode,
    /// Absent without undistortion, so stamps of runs without it keep their hash.
    #[serde(skip_serializing_if = "Option::is_none")]
    undistort: Option<&'a Undistort>,
    /// What the outputs hold (2: the features JSON is the ranked pool, the PNGs the budgeted
    /// P+L+M input; 1, unnamed: the shared 150 budget), so earlier stamps go stale.
    layout: u32,
}

/// Prepares a VOID-layout dataset into the prepared layout (`docs/prepared-layout.md`).
///
/// Reads `root/void_<density>/{train,test}_*.txt`; every frame of both lists is prepared (features
/// JSON, sparse depth and validity map, mesh depth and mask, `mesh_uv` CSV; image, ground truth,
/// K and pose linked or copied). A frame with a missing, truncated, wrongly formatted or wrongly
/// sized file is recorded in [`PrepareReport::failures`] and skipped; the run goes on. Errors are
/// only for what stops the whole run (unreadable lists, invalid configuration, unwritable output).
pub fn prepare_void(cfg: &PrepareVoidConfig) -> Result<PrepareReport> {
    let started = Instant::now();
    cfg.detect.validate().map_err(|e| PrepareError::Config(e.to_string()))?;
    cfg.mesh.validate().map_err(|e| PrepareError::Config(e.to_string()))?;
    validate_common(&cfg.out, cfg.offset, &cfg.root)?;
    crate::engine::validate_image_size(cfg.image_size)?;
    // Existence is checked per frame, so one missing file fails one frame, not the run; so does
    // a malformed list entry (outside the root, files that disagree).
    let (ds, bad) = VoidDataset::open_lenient(&cfg.root, cfg.density)?;
    let mut samples: Vec<std::result::Result<VoidSample, BadVoidEntry>> = Vec::new();
    let mut jobs: Vec<Job> = Vec::new();
    let mut seen: std::collections::HashMap<(String, String), usize> = Default::default();
    for split in Split::ALL {
        let list = ds.samples(split);
        let n = cfg.run.limit.map_or(list.len(), |l| l.min(list.len()));
        for s in &list[..n] {
            let key = (s.sequence.clone(), s.timestamp.clone());
            if let Some(&j) = seen.get(&key) {
                jobs[j].add_split(split);
                continue;
            }
            seen.insert(key, jobs.len());
            let mut inputs = vec![s.image.clone(), s.sparse_depth.clone(), s.validity_map.clone()];
            inputs.extend([s.ground_truth.clone(), s.intrinsics.clone()]);
            inputs.extend(s.absolute_pose.clone());
            jobs.push(Job::new(s.sequence.clone(), s.timestamp.clone(), split, samples.len()).with_inputs(inputs));
            samples.push(Ok(s.clone()));
        }
    }
    for b in bad {
        // A failed frame in the manifest (and a non-zero exit), never a silently shorter list.
        if cfg.run.limit.is_some_and(|l| b.index >= l) {
            continue;
        }
        jobs.push(Job::new(b.sequence.clone(), b.timestamp.clone(), b.split, samples.len()));
        samples.push(Err(b));
    }
    if jobs.is_empty() {
        return Err(PrepareError::Dataset { root: ds.density_dir(), message: "the train and test lists name no frames".into() });
    }
    let size = probe_image_size(cfg.image_size, samples.iter().flatten().map(|s| &s.image));
    if let Some(u) = &cfg.undistort {
        // Bad coefficients or a margin larger than the frames stop the run before any frame.
        let [w, h] = size.unwrap_or([640, 480]);
        UndistortMap::new(&structmdc_features::Intrinsics::VOID, &u.distortion, w, h, u.crop_margin)
            .map_err(|e| PrepareError::Config(format!("undistort: {e}")))?;
    }
    let hashed = Hashed {
        dataset: "void",
        version: env!("CARGO_PKG_VERSION"),
        root: &cfg.root,
        density: cfg.density,
        points: cfg.points,
        image_size: cfg.image_size,
        detect: &cfg.detect,
        mesh: &cfg.mesh,
        mode: cfg.mode,
        undistort: cfg.undistort.as_ref(),
        layout: crate::engine::LAYOUT,
    };
    let spec = RunSpec {
        dataset: "void",
        out: &cfg.out,
        run: &cfg.run,
        triplets: TripletRule::Sliding(cfg.offset),
        budget: cfg.detect.budget,
        release_mesh: false,
        started,
    };
    run_and_finish(spec, cfg, &hashed, &jobs, |job| match &samples[job.index] {
        Ok(s) => prepare_frame(cfg, s, size),
        Err(b) => Err(FrameError { file: b.list.clone(), message: format!("{}: {}", b.list.display(), b.message) }),
    })
}

/// VOID's VIO points: valid pixels of its sparse depth, depth as given, in farthest-point order
/// (VIO points have no response to rank them by; a budget's prefix of them is then spread out).
fn void_points(sparse: DepthMap, validity: &Mask) -> Vec<PointFeature> {
    let (w, h) = (sparse.width, sparse.height);
    spread_order(depth_points(&masked_depth(sparse, validity)), w, h, None)
}

/// A frame undistorted and cropped (`Undistort`): image bilinear, ground truth nearest, `K`
/// shifted; VIO points moved to where they undistort (exactly, not through a resampled map).
struct Undistorted {
    rgb: structmdc_features::RgbImage,
    gt: DepthMap,
    k: structmdc_features::Intrinsics,
    vio: Option<Vec<PointFeature>>,
}

fn undistort_frame(
    u: &Undistort,
    k: &structmdc_features::Intrinsics,
    rgb: &structmdc_features::RgbImage,
    gt: &DepthMap,
    vio: Option<Vec<PointFeature>>,
) -> Result<Undistorted, String> {
    let map = UndistortMap::new(k, &u.distortion, rgb.width(), rgb.height(), u.crop_margin).map_err(|e| e.to_string())?;
    let vio = vio.map(|points| {
        let moved = points.iter().filter_map(|p| map.map_point(p.x, p.y).map(|(x, y)| PointFeature { x, y, ..*p })).collect();
        spread_order(moved, map.width, map.height, None)
    });
    Ok(Undistorted { rgb: map.remap_rgb(rgb), gt: map.remap_depth(gt), k: map.intrinsics, vio })
}

fn prepare_frame(cfg: &PrepareVoidConfig, s: &VoidSample, size: Option<[u32; 2]>) -> Result<FrameDone, FrameError> {
    let mut sec = StageSeconds::default();
    let t = Instant::now();
    let k = read_intrinsics(&s.intrinsics)?;
    let rgb = read_rgb_at(&s.image, size)?;
    let (w, h) = rgb.dimensions();
    let gt = read_depth_png_sized(&s.ground_truth, w, h)?;
    let vio = match cfg.points {
        PointSource::Detect => None,
        PointSource::Void => {
            let sparse = read_depth_png_sized(&s.sparse_depth, w, h)?;
            let validity = read_validity_png_sized(&s.validity_map, w, h)?;
            Some(void_points(sparse, &validity))
        }
    };
    if let Some(p) = &s.absolute_pose {
        read_pose(p)?;
    }
    // Features are extracted from the undistorted frame, as the paper does: lines are straight
    // only there, and the sampled depth then lines up with the undistorted ground truth.
    let undistorted = match &cfg.undistort {
        None => None,
        Some(u) => Some(undistort_frame(u, &k, &rgb, &gt, vio.clone()).map_err(|e| FrameError::about(&s.image, e))?),
    };
    let (rgb_used, gt_used, k_used, vio) = match &undistorted {
        None => (&rgb, &gt, &k, vio),
        Some(u) => (&u.rgb, &u.gt, &u.k, u.vio.clone()),
    };
    sec.read = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let blame = |e: structmdc_detect::DetectError| FrameError::about(&s.image, e);
    let (features, stats) = match vio {
        None => extract_features(rgb_used, gt_used, k_used, &cfg.detect).map_err(blame)?,
        Some(points) => {
            // Lines only from detection (no corners): the pool's lines; every VIO point is kept.
            let mut det = detect_features(rgb_used, &cfg.detect).map_err(blame)?;
            det.corners.clear();
            let (mut ff, st) = sample_depth(&det, gt_used, k_used, &cfg.detect).map_err(blame)?;
            ff.points = points;
            (ff, st)
        }
    };
    sec.detect = t.elapsed().as_secs_f64();

    let (input, sketch) = cdt_sketch(&features, &cfg.detect.budget, &cfg.mesh, cfg.mode, &s.image, &mut sec)?;
    let (image, ground_truth, intrinsics) = match &undistorted {
        None => (Source::File(&s.image), Source::File(&s.ground_truth), Source::File(&s.intrinsics)),
        Some(u) => (Source::Data(&u.rgb), Source::Data(&u.gt), Source::Data(&u.k)),
    };
    let out = FrameOut {
        sequence: &s.sequence,
        timestamp: &s.timestamp,
        image,
        ground_truth,
        intrinsics,
        pose: s.absolute_pose.as_deref(),
        features: &features,
        input: &input,
        maps: Maps::Sketch(&sketch),
    };
    write_frame(&cfg.out, &out, cfg.run.hard_link, Some(stats), sec)
}
