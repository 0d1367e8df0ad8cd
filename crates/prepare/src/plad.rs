//! PLAD, the authors' release: per sequence `image/`, `ground_truth/`, `sparse_depth/`,
//! `validity_map/` (PNG, VOID conventions) and `mesh_uv/` (CSV, three `x,y` rows per triangle,
//! the authors' mesh). Features are the SLAM's own, recovered from its sparse depth, and the mesh
//! is its `mesh_uv` triangles with each vertex's depth looked up in that sparse depth (not a new
//! Delaunay of the features).
//!
//! The release has no line list: the SLAM drew its lines into the sparse depth as pixel runs, and
//! `crate::recover` splits the valid pixels (valid in `validity_map`, depth > 0) back into points
//! and lines (its module docs give the rules). So P (points only) and P+L differ on PLAD as in the
//! paper.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use structmdc_features::{read_depth_png_sized, read_intrinsics, read_validity_png_sized, Intrinsics, Split};
use structmdc_mesh::{depth_lookup, mesh_from_uv_triangles, read_mesh_uv_csv};

use crate::common::{list_dir, masked_depth, probe_image_size, read_rgb_at, run_and_finish, RunSpec};
use crate::engine::{validate_common, FrameDone, Job, PrepareReport, StageSeconds, TripletRule};
use crate::error::{FrameError, PrepareError, Result};
use crate::frame::{budget_input, rasterize_sketch, write_frame, FrameOut, Maps, Source};
use crate::recover::recover_features;
use crate::PreparePladConfig;

/// PLAD's native image size (its [`Intrinsics::PLAD`] refer to it).
pub const PLAD_SIZE: [u32; 2] = [1280, 720];

#[derive(Serialize)]
struct Hashed<'a> {
    dataset: &'static str,
    version: &'static str,
    root: &'a Path,
    test_sequences: &'a [String],
    image_size: Option<[u32; 2]>,
    mode: crate::FillMode,
    budget: &'a structmdc_features::FeatureBudget,
    layout: u32,
}

struct PladFrame {
    dir: PathBuf,
    timestamp: String,
}

/// Sequence folders: children of `root` (or of its children, for a release unpacked into
/// `train/` and `test/`) that hold an `image/` folder.
fn find_sequences(root: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    for d in list_dir(root)?.into_iter().filter(|p| p.is_dir()) {
        if d.join("image").is_dir() {
            out.push(d);
        } else {
            out.extend(list_dir(&d)?.into_iter().filter(|p| p.join("image").is_dir()));
        }
    }
    let mut seqs: Vec<(String, PathBuf)> =
        out.into_iter().filter_map(|p| Some((p.file_name()?.to_str()?.to_string(), p.clone()))).collect();
    seqs.sort();
    if let Some(w) = seqs.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(PrepareError::Dataset {
            root: root.to_path_buf(),
            message: format!("sequence {} appears twice: {} and {}", w[0].0, w[0].1.display(), w[1].1.display()),
        });
    }
    Ok(seqs)
}

/// Prepares PLAD into the prepared layout. Sequences named in `test_sequences` form the test
/// split, the others the training split (triplets in file-name order, offset `cfg.offset`).
pub fn prepare_plad(cfg: &PreparePladConfig) -> Result<PrepareReport> {
    let started = Instant::now();
    validate_common(&cfg.out, cfg.offset, &cfg.root)?;
    crate::engine::validate_image_size(cfg.image_size)?;
    cfg.budget.validate().map_err(PrepareError::Config)?;
    let seqs = find_sequences(&cfg.root)?;
    if seqs.is_empty() {
        return Err(PrepareError::Dataset { root: cfg.root.clone(), message: "no sequence folder with an image/ folder inside".into() });
    }
    let mut jobs = Vec::new();
    let mut frames = Vec::new();
    let mut per_split = [0usize; 2];
    for (name, dir) in &seqs {
        let split = if cfg.test_sequences.iter().any(|t| t == name) { Split::Test } else { Split::Train };
        for p in list_dir(&dir.join("image"))? {
            if p.extension().and_then(|e| e.to_str()) != Some("png") {
                continue;
            }
            let Some(ts) = p.file_stem().and_then(|s| s.to_str()) else { continue };
            let n = &mut per_split[split as usize];
            if cfg.run.limit.is_some_and(|l| *n >= l) {
                continue;
            }
            *n += 1;
            let file = |kind: &str, ext: &str| dir.join(kind).join(format!("{ts}.{ext}"));
            let inputs = vec![
                file("image", "png"),
                file("ground_truth", "png"),
                file("sparse_depth", "png"),
                file("validity_map", "png"),
                file("mesh_uv", "csv"),
                file("mesh_uv", "txt"),
                dir.join("K.txt"),
            ];
            jobs.push(Job::new(name.clone(), ts.to_string(), split, frames.len()).with_inputs(inputs));
            frames.push(PladFrame { dir: dir.clone(), timestamp: ts.to_string() });
        }
    }
    let size = probe_image_size(cfg.image_size, frames.iter().map(|f| f.dir.join("image").join(format!("{}.png", f.timestamp))));
    let hashed = Hashed {
        dataset: "plad",
        version: env!("CARGO_PKG_VERSION"),
        root: &cfg.root,
        test_sequences: &cfg.test_sequences,
        image_size: cfg.image_size,
        mode: cfg.mode,
        budget: &cfg.budget,
        layout: crate::engine::LAYOUT,
    };
    let spec = RunSpec {
        dataset: "plad",
        out: &cfg.out,
        run: &cfg.run,
        triplets: TripletRule::Sliding(cfg.offset),
        budget: cfg.budget,
        release_mesh: true,
        started,
    };
    run_and_finish(spec, cfg, &hashed, &jobs, |job| prepare_frame(cfg, &job.sequence, &frames[job.index], size))
}

fn prepare_frame(cfg: &PreparePladConfig, sequence: &str, f: &PladFrame, size: Option<[u32; 2]>) -> Result<FrameDone, FrameError> {
    let mut sec = StageSeconds::default();
    let t = Instant::now();
    let file = |kind: &str, ext: &str| f.dir.join(kind).join(format!("{}.{ext}", f.timestamp));
    let image = file("image", "png");
    let rgb = read_rgb_at(&image, size)?;
    let (w, h) = rgb.dimensions();
    let gt_path = file("ground_truth", "png");
    read_depth_png_sized(&gt_path, w, h)?;
    let sparse = read_depth_png_sized(file("sparse_depth", "png"), w, h)?;
    let validity = read_validity_png_sized(file("validity_map", "png"), w, h)?;
    let sparse = masked_depth(sparse, &validity);
    let k_path = f.dir.join("K.txt");
    let k = if k_path.is_file() {
        read_intrinsics(&k_path)?
    } else {
        // The release's constant K, at this image size.
        Intrinsics::PLAD.scaled(f64::from(w) / f64::from(PLAD_SIZE[0]), f64::from(h) / f64::from(PLAD_SIZE[1]))
    };
    let uv_csv = file("mesh_uv", "csv");
    let uv_path = if uv_csv.is_file() || !file("mesh_uv", "txt").is_file() { uv_csv } else { file("mesh_uv", "txt") };
    let triangles = read_mesh_uv_csv(&uv_path).map_err(|e| FrameError::about(&uv_path, e))?;
    sec.read = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let features = recover_features(&sparse, k, &cfg.budget);
    sec.detect = t.elapsed().as_secs_f64();
    let input = budget_input(&features, &cfg.budget);
    let t = Instant::now();
    let mesh = mesh_from_uv_triangles(&triangles, depth_lookup(&sparse));
    sec.mesh = t.elapsed().as_secs_f64();
    let sketch = rasterize_sketch(&input, mesh, cfg.mode, &structmdc_mesh::MeshConfig::default(), &mut sec);
    let out = FrameOut {
        sequence,
        timestamp: &f.timestamp,
        image: Source::File(&image),
        ground_truth: Source::File(&gt_path),
        intrinsics: Source::Data(&k),
        pose: None,
        features: &features,
        input: &input,
        maps: Maps::Sketch(&sketch),
    };
    write_frame(&cfg.out, &out, cfg.run.hard_link, None, sec)
}
