//! The authors' processed VOID (`void_parsed_line`, their Struct-MDC release of VOID):
//!
//! ```text
//! ROOT/void_parsed_line/data/<seq>/{image,mesh_depth,validity_map,ground_truth}/<ts>.png
//! ROOT/void_parsed_line/data/<seq>/K.txt
//! ROOT/void_parsed_line/{train,test}_{image,mesh_depth,validity_map,ground_truth,intrinsics}.txt
//! ```
//!
//! List entries are relative to ROOT (`void_parsed_line/data/<seq>/image/<ts>.png`), as in VOID.
//! The frames are their undistorted 640x480 frames cropped by 16 px a side (608x448), while
//! `K.txt` is the uncropped frame's: their loaders subtract `--cropped_margin` (16 in their VOID
//! scripts) from `cx` and `cy`, so the prepared `K.txt` is `K.txt` shifted by `cropped_margin`.
//!
//! Used as given: image, ground truth, mesh depth (their griddata sketch, 1/256 m steps, feature
//! pixels written over it) and validity map, linked or copied byte for byte. The features JSON,
//! the source of truth of a prepared frame, is recovered from their validity pixels with the mesh
//! depth there (the feature depths their sketch wrote), split into points and lines as PLAD's
//! (`crate::recover`). The manifest says `release_mesh`, so training and evaluation give the mesh
//! variants this mesh depth instead of a CDT of the features.
//!
//! Triplets and splits follow their `setup/setup_dataset_void.py`: per sequence folder, the images
//! in file-name order; a sequence named by any test-list image is a test sequence. For each frame
//! index `t` of a training sequence of `n` frames in `k .. n-2k` (their `range(start, n - offset -
//! start)` with `start = offset = k`, 5), the frame is the target of `(t-k, t, t+k)`; in a test
//! sequence every `t` in `0 .. n` with offset 0 (`(t, t, t)`, a test frame of the prepared layout).
//! Such a target is training data when the train image list names it, else test data when the test
//! list does, else unused. Neighbours come from the sequence folder, listed or not.
//!
//! Every listed frame is prepared (so a list entry naming a missing file is a failed frame, the file
//! named), and every neighbour a triplet needs; a triplet any of whose frames failed is left out.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use structmdc_features::{
    check_equal_lengths, lexical_abs, read_depth_png_sized, read_intrinsics, read_list, read_validity_png_sized, FeatureBudget, Mask, Split,
};

use crate::common::{list_dir, masked_depth, probe_image_size, read_rgb_at, run_and_finish, RunSpec};
use crate::engine::{validate_common, FrameDone, Job, PrepareReport, StageSeconds, TripletRule};
use crate::error::{FrameError, PrepareError, Result};
use crate::frame::{budget_input, write_frame, FrameOut, Maps, Source};
use crate::recover::recover_features;
use crate::{PrepareVoidAuthorsConfig, AUTHORS_VOID_DIR};

/// The per-sample lists of a split, in the order their setup reads them.
pub const AUTHORS_VOID_LIST_KINDS: [&str; 5] = ["image", "mesh_depth", "validity_map", "ground_truth", "intrinsics"];

#[derive(Serialize)]
struct Hashed<'a> {
    dataset: &'static str,
    version: &'static str,
    root: &'a Path,
    cropped_margin: u32,
    budget: &'a FeatureBudget,
    image_size: Option<[u32; 2]>,
    layout: u32,
}

/// One frame's inputs.
#[derive(Debug, Clone)]
struct Files {
    image: PathBuf,
    mesh_depth: PathBuf,
    validity_map: PathBuf,
    ground_truth: PathBuf,
    intrinsics: PathBuf,
}

impl Files {
    /// A frame of the sequence folder `seq_dir` by its file name stem.
    fn in_folder(seq_dir: &Path, ts: &str) -> Self {
        let f = |kind: &str| seq_dir.join(kind).join(format!("{ts}.png"));
        Files {
            image: f("image"),
            mesh_depth: f("mesh_depth"),
            validity_map: f("validity_map"),
            ground_truth: f("ground_truth"),
            intrinsics: seq_dir.join("K.txt"),
        }
    }
    fn all(&self) -> Vec<PathBuf> {
        vec![self.image.clone(), self.mesh_depth.clone(), self.validity_map.clone(), self.ground_truth.clone(), self.intrinsics.clone()]
    }
}

/// A job's source: its files, or why its list entry cannot be used (the list file at fault).
enum FrameSource {
    Files(Files),
    Bad { list: PathBuf, message: String },
}

/// One entry of a split's lists.
struct Row {
    split: Split,
    sequence: String,
    timestamp: String,
    source: FrameSource,
}

/// `(sequence, timestamp)` of `.../<seq>/<kind>/<ts>.<ext>`.
fn seq_and_stem(p: &Path) -> Option<(String, String)> {
    let stem = p.file_stem()?.to_str()?.to_string();
    let seq = p.parent()?.parent()?.file_name()?.to_str()?.to_string();
    Some((seq, stem))
}

/// A split's rows: the five lists read in parallel (missing lists or unequal lengths stop the run,
/// as their setup's asserts do); an entry outside the root, or files that disagree on sequence and
/// timestamp, make a bad row (a failed frame).
fn read_rows(root: &Path, dir: &Path, split: Split, limit: Option<usize>) -> Result<Vec<Row>> {
    let mut lists = Vec::new();
    for kind in AUTHORS_VOID_LIST_KINDS {
        let path = dir.join(format!("{}_{kind}.txt", split.name()));
        let entries = read_list(&path)?;
        lists.push((path, entries));
    }
    let lengths: Vec<(&Path, usize)> = lists.iter().map(|(p, e)| (p.as_path(), e.len())).collect();
    check_equal_lengths(&lengths)?;
    let root_abs = lexical_abs(root);
    let n = limit.map_or(lists[0].1.len(), |l| l.min(lists[0].1.len()));
    let mut rows = Vec::with_capacity(n);
    for i in 0..n {
        let image = &lists[0].1[i];
        let names = seq_and_stem(image);
        let (sequence, timestamp) = names
            .clone()
            .unwrap_or_else(|| ("?".to_string(), image.file_stem().and_then(|s| s.to_str()).map_or(format!("entry-{i}"), str::to_string)));
        let bad = |list: &Path, message: String| FrameSource::Bad { list: list.to_path_buf(), message };
        let source = if let Some((p, e)) = lists.iter().find(|(_, e)| !lexical_abs(&e[i]).starts_with(&root_abs)) {
            bad(p, format!("{}: entry {i} ({}) lies outside the data set root {}", p.display(), e[i].display(), root.display()))
        } else if names.is_none() {
            let p = &lists[0].0;
            bad(p, format!("{}: entry {i} ({}) is not <seq>/image/<ts>.png", p.display(), image.display()))
        } else if let Some((p, e)) = lists[1..4].iter().find(|(_, e)| seq_and_stem(&e[i]) != names) {
            bad(p, format!("{}: entry {i} ({}) does not match image {sequence}/{timestamp}", p.display(), e[i].display()))
        } else if lists[4].1[i].parent().and_then(Path::file_name).and_then(|s| s.to_str()) != Some(sequence.as_str()) {
            let (p, e) = &lists[4];
            bad(p, format!("{}: entry {i} ({}) is not the K.txt of sequence {sequence}", p.display(), e[i].display()))
        } else {
            FrameSource::Files(Files {
                image: image.clone(),
                mesh_depth: lists[1].1[i].clone(),
                validity_map: lists[2].1[i].clone(),
                ground_truth: lists[3].1[i].clone(),
                intrinsics: lists[4].1[i].clone(),
            })
        };
        rows.push(Row { split, sequence, timestamp, source });
    }
    Ok(rows)
}

/// The PNG file stems of a sequence's `image/` folder in file-name order (their `sorted(glob(...))`;
/// hidden files are not matched by a glob's `*`).
fn folder_frames(seq_dir: &Path) -> Result<Vec<String>> {
    let dir = seq_dir.join("image");
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    Ok(list_dir(&dir)?
        .into_iter()
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("png"))
        .filter_map(|p| p.file_stem().and_then(|s| s.to_str()).map(str::to_string))
        .filter(|s| !s.starts_with('.'))
        .collect())
}

/// The frames a run prepares and the triplets among them.
struct Plan {
    jobs: Vec<Job>,
    sources: Vec<FrameSource>,
    triplets: Vec<[usize; 3]>,
}

impl Plan {
    /// The job of `(seq, ts)`, made from the sequence folder when no list names it.
    fn job(&mut self, index: &mut HashMap<(String, String), usize>, seq: &str, ts: &str, seq_dir: &Path) -> usize {
        *index.entry((seq.to_string(), ts.to_string())).or_insert_with(|| {
            let files = Files::in_folder(seq_dir, ts);
            self.jobs.push(Job::neighbour(seq.to_string(), ts.to_string(), self.sources.len()).with_inputs(files.all()));
            self.sources.push(FrameSource::Files(files));
            self.jobs.len() - 1
        })
    }
}

/// Lists, sequence folders and their setup's ranges into jobs and triplets (module docs).
fn plan(cfg: &PrepareVoidAuthorsConfig, dir: &Path) -> Result<Plan> {
    let mut rows = read_rows(&cfg.root, dir, Split::Train, cfg.run.limit)?;
    rows.extend(read_rows(&cfg.root, dir, Split::Test, cfg.run.limit)?);
    // A test sequence is one a test image entry names (even one outside the limit).
    let test_sequences: HashSet<String> =
        read_list(dir.join(format!("{}_image.txt", Split::Test.name())))?.iter().filter_map(|p| seq_and_stem(p).map(|s| s.0)).collect();
    let mut p = Plan { jobs: Vec::new(), sources: Vec::new(), triplets: Vec::new() };
    let mut index: HashMap<(String, String), usize> = HashMap::new();
    let mut listed: HashMap<(String, String), [bool; 2]> = HashMap::new();
    for row in rows {
        let key = (row.sequence.clone(), row.timestamp.clone());
        listed.entry(key.clone()).or_default()[row.split as usize] = true;
        if index.contains_key(&key) {
            continue; // listed in both splits: one frame
        }
        let inputs = match &row.source {
            FrameSource::Files(f) => f.all(),
            FrameSource::Bad { .. } => Vec::new(),
        };
        index.insert(key, p.jobs.len());
        p.jobs.push(Job::neighbour(row.sequence, row.timestamp, p.sources.len()).with_inputs(inputs));
        p.sources.push(row.source);
    }
    let data = dir.join("data");
    if !data.is_dir() {
        return Err(PrepareError::Dataset { root: dir.to_path_buf(), message: "no data/ folder of sequences".into() });
    }
    let mut sequences: BTreeMap<String, PathBuf> = BTreeMap::new();
    for d in list_dir(&data)?.into_iter().filter(|d| d.is_dir()) {
        if let Some(name) = d.file_name().and_then(|s| s.to_str()) {
            sequences.insert(name.to_string(), d.clone());
        }
    }
    let k = cfg.offset;
    for (seq, seq_dir) in &sequences {
        let frames = folder_frames(seq_dir)?;
        let (start, offset) = if test_sequences.contains(seq) { (0, 0) } else { (k, k) };
        for t in start..frames.len().saturating_sub(offset + start) {
            let split = match listed.get(&(seq.clone(), frames[t].clone())) {
                Some([true, _]) => Split::Train,
                Some([false, true]) => Split::Test,
                _ => continue, // their "unused" frames
            };
            let target = p.job(&mut index, seq, &frames[t], seq_dir);
            match split {
                Split::Train => {
                    p.jobs[target].train = true;
                    let prev = p.job(&mut index, seq, &frames[t - offset], seq_dir);
                    let next = p.job(&mut index, seq, &frames[t + offset], seq_dir);
                    p.triplets.push([prev, target, next]);
                }
                Split::Test => p.jobs[target].test = true,
            }
        }
    }
    Ok(p)
}

/// Prepares the authors' processed VOID (`root/void_parsed_line`) into the prepared layout
/// (`docs/prepared-layout.md`; module docs for what is used as given and which triplets are made).
/// A frame with a missing, truncated, wrongly formatted or wrongly sized file, or a bad list entry,
/// is recorded in [`PrepareReport::failures`]; the run goes on.
pub fn prepare_void_authors(cfg: &PrepareVoidAuthorsConfig) -> Result<PrepareReport> {
    let started = Instant::now();
    validate_common(&cfg.out, cfg.offset, &cfg.root)?;
    crate::engine::validate_image_size(cfg.image_size)?;
    cfg.budget.validate().map_err(PrepareError::Config)?;
    let dir = cfg.root.join(AUTHORS_VOID_DIR);
    if !dir.is_dir() {
        return Err(PrepareError::Dataset {
            root: cfg.root.clone(),
            message: format!("no {AUTHORS_VOID_DIR}/ folder (--root names the folder that holds it)"),
        });
    }
    let plan = plan(cfg, &dir)?;
    if plan.jobs.is_empty() {
        return Err(PrepareError::Dataset { root: dir, message: "the train and test lists name no frames".into() });
    }
    let size = probe_image_size(
        cfg.image_size,
        plan.sources.iter().filter_map(|s| match s {
            FrameSource::Files(f) => Some(&f.image),
            FrameSource::Bad { .. } => None,
        }),
    );
    let hashed = Hashed {
        dataset: "void-authors",
        version: env!("CARGO_PKG_VERSION"),
        root: &cfg.root,
        cropped_margin: cfg.cropped_margin,
        budget: &cfg.budget,
        image_size: cfg.image_size,
        layout: crate::engine::LAYOUT,
    };
    let spec = RunSpec {
        dataset: "void-authors",
        out: &cfg.out,
        run: &cfg.run,
        triplets: TripletRule::Explicit(plan.triplets),
        budget: cfg.budget,
        release_mesh: true,
        started,
    };
    let sources = &plan.sources;
    run_and_finish(spec, cfg, &hashed, &plan.jobs, |job| match &sources[job.index] {
        FrameSource::Files(f) => prepare_frame(cfg, job, f, size),
        FrameSource::Bad { list, message } => Err(FrameError { file: list.clone(), message: message.clone() }),
    })
}

fn prepare_frame(cfg: &PrepareVoidAuthorsConfig, job: &Job, f: &Files, size: Option<[u32; 2]>) -> Result<FrameDone, FrameError> {
    let mut sec = StageSeconds::default();
    let t = Instant::now();
    let margin = f64::from(cfg.cropped_margin);
    let k = read_intrinsics(&f.intrinsics)?.cropped(margin, margin);
    let rgb = read_rgb_at(&f.image, size)?;
    let (w, h) = rgb.dimensions();
    read_depth_png_sized(&f.ground_truth, w, h)?;
    let mesh = read_depth_png_sized(&f.mesh_depth, w, h)?;
    let validity = read_validity_png_sized(&f.validity_map, w, h)?;
    sec.read = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let mesh_mask = Mask::from_depth(&mesh);
    // Their sketch wrote the feature depths over the mesh at the feature pixels.
    let sparse = masked_depth(mesh, &validity);
    let features = recover_features(&sparse, k, &cfg.budget);
    let input = budget_input(&features, &cfg.budget);
    sec.detect = t.elapsed().as_secs_f64();
    let out = FrameOut {
        sequence: &job.sequence,
        timestamp: &job.timestamp,
        image: Source::File(&f.image),
        ground_truth: Source::File(&f.ground_truth),
        intrinsics: Source::Data(&k),
        pose: None,
        features: &features,
        input: &input,
        maps: Maps::Release { mesh_depth: &f.mesh_depth, validity: &f.validity_map, sparse: &sparse, mesh_mask: &mesh_mask },
    };
    write_frame(&cfg.out, &out, cfg.run.hard_link, None, sec)
}
