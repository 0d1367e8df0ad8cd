//! The dataset-independent half of a preparation run: frames in parallel over a rayon pool with
//! a progress bar, resumption from per-frame stamps, failures recorded rather than fatal, totals
//! summed as frames finish (memory flat in the number of frames), and at the end the triplet
//! list, the test list and `manifest.json`.
//!
//! Resumption: after a frame's outputs are all written, a stamp `<seq>/.done/<ts>.json` is
//! written (atomically, last) holding the configuration hash, the outputs and the frame's
//! statistics. A frame whose stamp has the run's hash and whose outputs all exist is skipped and
//! its statistics are read back from the stamp, so a resumed run's manifest still counts every
//! frame. A changed configuration changes the hash, so every frame is prepared again.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use structmdc_detect::SamplingStats;
use structmdc_features::{atomic_write, atomic_write_bytes, layout, FeatureBudget, FileKind, PreparedFrame, Split};
use structmdc_mesh::{EmptyCounts, MeshStats};

use crate::error::{FailedFrame, FrameError, PrepareError, Result};
use crate::RunOptions;

/// What a frame's outputs hold, hashed into every stamp (2: the features JSON is the ranked pool
/// for the budget, the PNGs the budgeted P+L+M input; before it, the shared 150 budget).
pub(crate) const LAYOUT: u32 = 2;

/// One frame to prepare: where it goes in the output and which splits list it (a frame listed in
/// both, as a one-sequence synthetic set is, is prepared once). `index` points into the dataset
/// module's own list of sources.
#[derive(Debug, Clone)]
pub(crate) struct Job {
    pub sequence: String,
    pub timestamp: String,
    pub train: bool,
    pub test: bool,
    pub index: usize,
    /// The input files the frame's outputs are made from: their size and modification time go
    /// into the stamp, so a changed input makes the frame stale.
    pub inputs: Vec<PathBuf>,
}

impl Job {
    pub fn new(sequence: String, timestamp: String, split: Split, index: usize) -> Self {
        Self { sequence, timestamp, train: split == Split::Train, test: split == Split::Test, index, inputs: Vec::new() }
    }

    /// A frame of neither split: prepared because a triplet names it as a neighbour (the authors'
    /// processed VOID takes neighbours from the sequence folder, listed or not).
    pub fn neighbour(sequence: String, timestamp: String, index: usize) -> Self {
        Self { sequence, timestamp, train: false, test: false, index, inputs: Vec::new() }
    }

    pub fn with_inputs(mut self, inputs: Vec<PathBuf>) -> Self {
        self.inputs = inputs;
        self
    }
    pub fn add_split(&mut self, split: Split) {
        match split {
            Split::Train => self.train = true,
            Split::Test => self.test = true,
        }
    }
    /// The frame's place in the prepared layout.
    pub fn frame(&self) -> PreparedFrame {
        PreparedFrame::new(self.sequence.as_str(), self.timestamp.as_str())
    }
    pub fn in_split(&self, split: Split) -> bool {
        match split {
            Split::Train => self.train,
            Split::Test => self.test,
        }
    }
}

/// Seconds spent in each stage, summed over frames (CPU-seconds when threads run in parallel).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageSeconds {
    /// Decoding the inputs (PNG, HDF5, text).
    pub read: f64,
    /// Feature detection and ground-truth depth sampling.
    pub detect: f64,
    /// Constrained Delaunay meshing.
    pub mesh: f64,
    /// Mesh depth and sparse depth rasterisation.
    pub raster: f64,
    /// Encoding and writing the outputs, linking the copied inputs.
    pub write: f64,
}

impl StageSeconds {
    fn add(&mut self, o: &StageSeconds) {
        self.read += o.read;
        self.detect += o.detect;
        self.mesh += o.mesh;
        self.raster += o.raster;
        self.write += o.write;
    }
    pub fn total(&self) -> f64 {
        self.read + self.detect + self.mesh + self.raster + self.write
    }
}

/// What one frame contributed (also stored in its stamp).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameStats {
    /// Point and line features written to the features JSON (the ranked pool).
    pub points: usize,
    pub lines: usize,
    /// Point and line features of the budgeted P+L+M input (`apply_budget(pool, budget, true)`):
    /// what the sparse depth, validity and mesh files were made from.
    #[serde(default)]
    pub input_points: usize,
    #[serde(default)]
    pub input_lines: usize,
    /// Non-zero pixels of the sparse depth map (points and line pixels).
    pub sparse_pixels: usize,
    /// Pixels inside the mesh (mesh mask set).
    pub mesh_pixels: usize,
    pub triangles: usize,
    /// Detection and depth-sampling counts (absent where features are not detected: PLAD).
    pub detect: Option<SamplingStats>,
    /// The mesh's statistics.
    pub mesh: MeshStats,
    pub seconds: StageSeconds,
}

/// Smallest, largest and summed count over frames (mean = `total / frames`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CountRange {
    pub min: usize,
    pub max: usize,
    pub total: usize,
}

impl CountRange {
    fn add(&mut self, first: bool, n: usize) {
        self.min = if first { n } else { self.min.min(n) };
        self.max = self.max.max(n);
        self.total += n;
    }
    /// Mean over `frames` (0 when there are none).
    pub fn mean(&self, frames: usize) -> f64 {
        if frames == 0 {
            0.0
        } else {
            self.total as f64 / frames as f64
        }
    }
}

/// Per-frame feature counts over the prepared and skipped frames: the stored pool (features JSON)
/// and the budgeted P+L+M input (the PNGs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PerFrameCounts {
    pub frames: usize,
    /// Stored points and lines a frame.
    pub points: CountRange,
    pub lines: CountRange,
    /// Points and lines a frame of the P+L+M input.
    pub input_points: CountRange,
    pub input_lines: CountRange,
}

impl PerFrameCounts {
    fn add(&mut self, s: &FrameStats) {
        let first = self.frames == 0;
        self.points.add(first, s.points);
        self.lines.add(first, s.lines);
        self.input_points.add(first, s.input_points);
        self.input_lines.add(first, s.input_lines);
        self.frames += 1;
    }
}

/// The summed statistics of all frames prepared or skipped (failed frames contribute nothing).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FeatureTotals {
    /// Points and lines stored in the features JSON, summed over frames.
    pub points: usize,
    pub lines: usize,
    /// Per-frame counts of the stored pool and of the P+L+M input.
    pub per_frame: PerFrameCounts,
    pub sparse_pixels: usize,
    pub mesh_pixels: usize,
    pub triangles: usize,
    /// Detected, kept and rejected-by-reason counts of detection and sampling.
    pub detect: SamplingStats,
    /// Mesh counts summed over frames (`MeshStats += `): kept, dropped by reason
    /// (`points_dropped`, `lines_dropped`), merges, crossings (`empty_reason` is `None`: see
    /// `empty_meshes`).
    pub mesh: MeshStats,
    /// Frames whose mesh has no triangles, by reason.
    #[serde(default)]
    pub empty_meshes: EmptyCounts,
}

impl FeatureTotals {
    fn add(&mut self, s: &FrameStats) {
        self.points += s.points;
        self.lines += s.lines;
        self.per_frame.add(s);
        self.sparse_pixels += s.sparse_pixels;
        self.mesh_pixels += s.mesh_pixels;
        self.triangles += s.triangles;
        if let Some(d) = &s.detect {
            self.detect += *d;
        }
        self.mesh += &s.mesh;
        if let Some(r) = s.mesh.empty_reason {
            self.empty_meshes.add(r);
        }
    }
}

/// A frame's result: its statistics and its outputs (paths relative to the output folder).
pub(crate) struct FrameDone {
    pub stats: FrameStats,
    pub outputs: Vec<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Stamp {
    config_hash: String,
    /// The inputs as they were when the frame was read (a stamp without them, from an older
    /// version, does not parse and the frame is prepared again).
    inputs: Vec<InputStamp>,
    outputs: Vec<String>,
    stats: FrameStats,
}

/// An input file's identity for staleness: size and modification time (`None`: it did not exist).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct InputStamp {
    path: PathBuf,
    size: Option<u64>,
    modified_ns: Option<u128>,
}

fn input_stamps(inputs: &[PathBuf]) -> Vec<InputStamp> {
    inputs
        .iter()
        .map(|p| {
            let meta = std::fs::metadata(p).ok();
            let modified_ns = meta
                .as_ref()
                .and_then(|m| m.modified().ok())
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map(|d| d.as_nanos());
            InputStamp { path: p.clone(), size: meta.map(|m| m.len()), modified_ns }
        })
        .collect()
}

/// A sequence or timestamp that the prepared layout cannot hold: the triplet and test lists are
/// whitespace-separated, and list readers skip lines starting with `#` as comments.
fn layout_name_problem(what: &str, name: &str) -> Option<String> {
    let bad = name.is_empty()
        || name.starts_with('#')
        || name.starts_with('.')
        || name.chars().any(|c| c.is_whitespace() || c.is_control() || c == '/' || c == '\\');
    bad.then(|| {
        format!(
            "{what} name {name:?} cannot be written to the prepared layout's lists (they are whitespace-separated \
             and a leading '#' reads as a comment): rename it without whitespace, control characters, slashes \
             or a leading '#' or '.'"
        )
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Status {
    Prepared,
    Skipped,
    Failed,
}

impl Status {
    pub fn ok(self) -> bool {
        self != Status::Failed
    }
}

/// Timing of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall time of the whole run, seconds (listing, frames, lists, manifest).
    pub total_s: f64,
    /// Wall time of the frame loop, seconds.
    pub frames_s: f64,
    /// Frames prepared (not skipped) per second of the frame loop.
    pub frames_per_s: f64,
    pub threads: usize,
    pub stage_seconds: StageSeconds,
}

/// What a preparation run did; also written as `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PrepareReport {
    /// `void`, `void-authors` (the authors' processed VOID), `nyu` or `plad`.
    pub dataset: String,
    /// Version of structmdc-prepare that wrote it.
    pub version: String,
    /// The configuration, as given.
    pub config: serde_json::Value,
    /// The feature budget the features JSON serves and the PNGs hold the P+L+M input of
    /// (`FeatureBudget::paper()` for VOID and NYUv2 by default, `unconstrained` for PLAD).
    pub budget: FeatureBudget,
    /// Hash of the output-relevant part of the configuration (the per-frame stamps carry it).
    pub config_hash: String,
    /// The `mesh_depth/` files are the release's own mesh (PLAD's `mesh_uv` triangles, the
    /// authors' processed VOID's mesh depth as given), not a CDT of the features: training and
    /// evaluation give the mesh variants these files instead of re-meshing the features. Older
    /// manifests lack it (read as `false`); training takes an old `plad` manifest's mesh as the
    /// release's all the same.
    #[serde(default)]
    pub release_mesh: bool,
    pub out: PathBuf,
    pub train_frames: usize,
    pub test_frames: usize,
    pub prepared: usize,
    /// Frames already prepared with this configuration (resumed runs).
    pub skipped: usize,
    pub failed: usize,
    /// Failed frames, sorted by sequence and timestamp.
    pub failures: Vec<FailedFrame>,
    /// Lines of `train_triplets.txt` and `test_frames.txt`.
    pub train_triplets: usize,
    pub test_listed: usize,
    pub features: FeatureTotals,
    pub timing: Timing,
}

impl PrepareReport {
    /// A few lines for a terminal: counts, throughput, failures.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "prepared {} {} frames into {} ({} train, {} test): {} prepared, {} skipped, {} failed; \
             {} train triplets, {} test frames\n\
             features (budget {}): {} points, {} lines stored ({:.1} and {:.1} a frame); \
             P+L+M input {:.1} points and {:.1} lines a frame{}; {:.1} frames/s over {:.1} s on {} threads",
            self.prepared + self.skipped,
            self.dataset,
            self.out.display(),
            self.train_frames,
            self.test_frames,
            self.prepared,
            self.skipped,
            self.failed,
            self.train_triplets,
            self.test_listed,
            self.budget.label(),
            self.features.points,
            self.features.lines,
            self.features.per_frame.points.mean(self.features.per_frame.frames),
            self.features.per_frame.lines.mean(self.features.per_frame.frames),
            self.features.per_frame.input_points.mean(self.features.per_frame.frames),
            self.features.per_frame.input_lines.mean(self.features.per_frame.frames),
            if self.release_mesh { " (mesh depth: the release's own)" } else { "" },
            self.timing.frames_per_s,
            self.timing.frames_s,
            self.timing.threads,
        );
        for f in self.failures.iter().take(20) {
            s.push_str(&format!("\nFAILED {}/{}: {}", f.sequence, f.timestamp, f.message));
        }
        if self.failures.len() > 20 {
            s.push_str(&format!("\n... and {} more failures (see manifest.json)", self.failures.len() - 20));
        }
        s
    }
}

/// Checks what every preparation needs of its configuration, and that the output folder neither
/// is, lies inside, nor holds the data set root (`prepare-void --out ROOT/void_150/data` would
/// rewrite VOID's own `sparse_depth/`): refused before anything is written.
pub(crate) fn validate_common(out: &Path, offset: usize, root: &Path) -> Result<()> {
    if out.as_os_str().is_empty() {
        return Err(PrepareError::Config("out (the prepared dataset's folder) is empty".into()));
    }
    if root.as_os_str().is_empty() {
        return Err(PrepareError::Config("root (the source data set's folder) is empty".into()));
    }
    structmdc_features::refuse_output_over_inputs(out, &[("data set root", root)]).map_err(structmdc_features::FeaturesError::from)?;
    if offset == 0 {
        return Err(PrepareError::Config("offset must be at least 1 (triplets are t-k, t, t+k)".into()));
    }
    Ok(())
}

/// A required frame size, when given, must be positive.
pub(crate) fn validate_image_size(size: Option<[u32; 2]>) -> Result<()> {
    match size {
        Some([w, h]) if w == 0 || h == 0 => Err(PrepareError::Config(format!("image_size {w}x{h} must be positive in both dimensions"))),
        _ => Ok(()),
    }
}

/// Hex SHA-256 of the JSON of `v` (serde_json writes struct fields in declaration order, so the
/// hash is stable for a given configuration).
pub(crate) fn config_hash<T: Serialize>(v: &T) -> String {
    let bytes = serde_json::to_vec(v).unwrap_or_default();
    let digest = Sha256::digest(&bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

fn stamp_path(out: &Path, job: &Job) -> PathBuf {
    job.frame().path(out, FileKind::Stamp)
}

/// The stamp's statistics when the frame is done with this configuration, from inputs of the same
/// size and modification time as now, and all its outputs exist.
fn done_stats(out: &Path, job: &Job, hash: &str) -> Option<FrameStats> {
    let text = std::fs::read(stamp_path(out, job)).ok()?;
    let stamp: Stamp = serde_json::from_slice(&text).ok()?;
    (stamp.config_hash == hash && stamp.inputs == input_stamps(&job.inputs) && stamp.outputs.iter().all(|o| out.join(o).is_file()))
        .then_some(stamp.stats)
}

/// Prepares one frame: the stale stamp goes first (so an interrupted rewrite never leaves a frame
/// that claims one configuration and holds another), the new one is written last.
fn prepare_one<F>(out: &Path, job: &Job, hash: &str, prepare: &F) -> std::result::Result<FrameStats, FrameError>
where
    F: Fn(&Job) -> std::result::Result<FrameDone, FrameError> + Sync,
{
    let path = stamp_path(out, job);
    for (what, name) in [("sequence", &job.sequence), ("timestamp", &job.timestamp)] {
        if let Some(message) = layout_name_problem(what, name) {
            let file = job.inputs.first().cloned().unwrap_or_else(|| out.join(&job.sequence));
            return Err(FrameError { message: format!("{}: {message}", file.display()), file });
        }
    }
    match std::fs::remove_file(&path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(FrameError::about(&path, e)),
    }
    // Taken before reading: an input changed while the frame is prepared makes it stale next time.
    let inputs = input_stamps(&job.inputs);
    let done = prepare(job)?;
    let stamp = Stamp { config_hash: hash.to_string(), inputs, outputs: done.outputs, stats: done.stats };
    let bytes = serde_json::to_vec(&stamp).map_err(|e| FrameError::about(&path, e))?;
    atomic_write_bytes(&path, &bytes)?;
    Ok(stamp.stats)
}

pub(crate) struct RunOutcome {
    pub statuses: Vec<Status>,
    pub failures: Vec<FailedFrame>,
    pub totals: FeatureTotals,
    pub seconds: StageSeconds,
    pub prepared: usize,
    pub skipped: usize,
    pub frames_s: f64,
    pub threads: usize,
}

#[derive(Default)]
struct Acc {
    failures: Vec<FailedFrame>,
    totals: FeatureTotals,
    seconds: StageSeconds,
    prepared: usize,
    skipped: usize,
}

/// Prepares every job with `prepare` (in parallel), skipping the ones already done.
pub(crate) fn run_frames<F>(jobs: &[Job], out: &Path, hash: &str, opts: &RunOptions, label: &str, prepare: F) -> Result<RunOutcome>
where
    F: Fn(&Job) -> std::result::Result<FrameDone, FrameError> + Sync,
{
    std::fs::create_dir_all(out).map_err(|e| PrepareError::io(out, e))?;
    let bar = if opts.progress { ProgressBar::new(jobs.len() as u64) } else { ProgressBar::hidden() };
    if opts.progress {
        bar.set_draw_target(ProgressDrawTarget::stderr());
        if let Ok(style) =
            ProgressStyle::with_template("{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} frames ({per_sec}, eta {eta}) {msg}")
        {
            bar.set_style(style);
        }
        bar.set_prefix(label.to_string());
    }
    let acc = Mutex::new(Acc::default());
    let one = |job: &Job| -> Status {
        let status = match (!opts.force).then(|| done_stats(out, job, hash)).flatten() {
            Some(stats) => {
                let mut a = acc.lock().unwrap_or_else(|p| p.into_inner());
                a.totals.add(&stats);
                a.skipped += 1;
                Status::Skipped
            }
            None => {
                let result = prepare_one(out, job, hash, &prepare);
                let mut a = acc.lock().unwrap_or_else(|p| p.into_inner());
                match result {
                    Ok(stats) => {
                        a.totals.add(&stats);
                        a.seconds.add(&stats.seconds);
                        a.prepared += 1;
                        Status::Prepared
                    }
                    Err(e) => {
                        a.failures.push(FailedFrame {
                            sequence: job.sequence.clone(),
                            timestamp: job.timestamp.clone(),
                            file: e.file,
                            message: e.message,
                        });
                        bar.set_message(format!("{} failed", a.failures.len()));
                        Status::Failed
                    }
                }
            }
        };
        bar.inc(1);
        status
    };
    let start = Instant::now();
    let (statuses, threads) = match opts.threads {
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n.max(1))
                .build()
                .map_err(|e| PrepareError::Config(format!("cannot start {n} worker threads: {e}")))?;
            (pool.install(|| jobs.par_iter().map(one).collect::<Vec<_>>()), n.max(1))
        }
        None => (jobs.par_iter().map(one).collect::<Vec<_>>(), rayon::current_num_threads()),
    };
    let frames_s = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let mut a = acc.into_inner().unwrap_or_else(|p| p.into_inner());
    a.failures.sort_by(|x, y| (&x.sequence, &x.timestamp).cmp(&(&y.sequence, &y.timestamp)));
    Ok(RunOutcome {
        statuses,
        failures: a.failures,
        totals: a.totals,
        seconds: a.seconds,
        prepared: a.prepared,
        skipped: a.skipped,
        frames_s,
        threads,
    })
}

/// Sort key of a timestamp: numerically when it parses (VOID's `1552097915.2416`, NYU's `00042`),
/// else as text after all numeric ones.
fn ts_key(ts: &str) -> (u8, f64, &str) {
    match ts.parse::<f64>() {
        Ok(x) if x.is_finite() => (0, x, ts),
        _ => (1, 0.0, ts),
    }
}

pub(crate) fn sort_by_timestamp(idx: &mut [usize], jobs: &[Job]) {
    idx.sort_by(|&a, &b| {
        let (ka, kb) = (ts_key(&jobs[a].timestamp), ts_key(&jobs[b].timestamp));
        ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1)).then(ka.2.cmp(kb.2))
    });
}

/// How a run's training triplets are made.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum TripletRule {
    /// `(t-k, t, t+k)` over each training sequence's listed frames ([`triplets`]).
    Sliding(usize),
    /// These `[prev, target, next]` job indices, in this order (the authors' processed VOID, whose
    /// setup picks them from the sequence folders); one whose frame failed is left out.
    Explicit(Vec<[usize; 3]>),
}

impl TripletRule {
    fn lines(&self, jobs: &[Job], statuses: &[Status]) -> Vec<String> {
        match self {
            TripletRule::Sliding(k) => triplets(jobs, statuses, *k),
            TripletRule::Explicit(list) => list
                .iter()
                .filter(|t| t.iter().all(|&i| statuses[i].ok()))
                .map(|&[p, t, n]| format!("{} {} {}", jobs[p].frame(), jobs[t].frame(), jobs[n].frame()))
                .collect(),
        }
    }
}

/// Training triplets `(t-k, t, t+k)`: per training sequence (sorted by name), frames ordered by
/// timestamp, positions counted over all listed frames of the sequence; a triplet any of whose
/// frames failed is left out (its spacing would no longer be `k`).
pub(crate) fn triplets(jobs: &[Job], statuses: &[Status], k: usize) -> Vec<String> {
    let mut by_seq: std::collections::BTreeMap<&str, Vec<usize>> = Default::default();
    for (i, j) in jobs.iter().enumerate() {
        if j.train {
            by_seq.entry(&j.sequence).or_default().push(i);
        }
    }
    let mut lines = Vec::new();
    if k == 0 {
        return lines;
    }
    for (_, mut idx) in by_seq {
        sort_by_timestamp(&mut idx, jobs);
        for w in k..idx.len().saturating_sub(k) {
            let (p, t, n) = (idx[w - k], idx[w], idx[w + k]);
            if statuses[p].ok() && statuses[t].ok() && statuses[n].ok() {
                lines.push(format!("{} {} {}", jobs[p].frame(), jobs[t].frame(), jobs[n].frame()));
            }
        }
    }
    lines
}

/// Test frames that were prepared, per sequence (sorted by name), ordered by timestamp.
pub(crate) fn test_frames(jobs: &[Job], statuses: &[Status]) -> Vec<String> {
    let mut by_seq: std::collections::BTreeMap<&str, Vec<usize>> = Default::default();
    for (i, j) in jobs.iter().enumerate() {
        if j.test && statuses[i].ok() {
            by_seq.entry(&j.sequence).or_default().push(i);
        }
    }
    let mut lines = Vec::new();
    for (_, mut idx) in by_seq {
        sort_by_timestamp(&mut idx, jobs);
        lines.extend(idx.iter().map(|&i| jobs[i].frame().to_string()));
    }
    lines
}

fn write_lines(path: &Path, lines: &[String]) -> Result<()> {
    atomic_write(path, |w| lines.iter().try_for_each(|l| writeln!(w, "{l}"))).map_err(PrepareError::from)
}

/// What [`finish`] says about the data set besides the frames.
pub(crate) struct Described<'a> {
    pub dataset: &'a str,
    pub config: serde_json::Value,
    pub budget: FeatureBudget,
    pub hash: String,
    pub release_mesh: bool,
}

/// Writes `train_triplets.txt`, `test_frames.txt` and `manifest.json`; returns the report.
pub(crate) fn finish(
    described: Described<'_>,
    out: &Path,
    jobs: &[Job],
    outcome: RunOutcome,
    rule: &TripletRule,
    started: Instant,
    progress: bool,
) -> Result<PrepareReport> {
    let Described { dataset, config, budget, hash, release_mesh } = described;
    let trip = rule.lines(jobs, &outcome.statuses);
    let test = test_frames(jobs, &outcome.statuses);
    write_lines(&out.join(layout::TRAIN_TRIPLETS_FILE), &trip)?;
    write_lines(&out.join(layout::TEST_FRAMES_FILE), &test)?;
    let count = |s: Split| jobs.iter().filter(|j| j.in_split(s)).count();
    let mut report = PrepareReport {
        dataset: dataset.to_string(),
        version: env!("CARGO_PKG_VERSION").to_string(),
        config,
        budget,
        config_hash: hash,
        release_mesh,
        out: out.to_path_buf(),
        train_frames: count(Split::Train),
        test_frames: count(Split::Test),
        prepared: outcome.prepared,
        skipped: outcome.skipped,
        failed: outcome.failures.len(),
        failures: outcome.failures,
        train_triplets: trip.len(),
        test_listed: test.len(),
        features: outcome.totals,
        timing: Timing {
            total_s: 0.0,
            frames_s: outcome.frames_s,
            frames_per_s: if outcome.frames_s > 0.0 { outcome.prepared as f64 / outcome.frames_s } else { 0.0 },
            threads: outcome.threads,
            stage_seconds: outcome.seconds,
        },
    };
    report.timing.total_s = started.elapsed().as_secs_f64();
    let path = out.join(layout::MANIFEST_FILE);
    let bytes = serde_json::to_vec_pretty(&report).map_err(|e| PrepareError::Config(format!("manifest: {e}")))?;
    atomic_write_bytes(&path, &bytes)?;
    if progress {
        eprintln!("{}", report.summary());
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn job(seq: &str, ts: &str, split: Split) -> Job {
        Job::new(seq.into(), ts.into(), split, 0)
    }

    #[test]
    fn totals_sum_mesh_stats_and_count_empty_meshes() {
        let frame = |points_in: usize, empty_reason| FrameStats {
            mesh: MeshStats { points_in, empty_reason, ..MeshStats::default() },
            ..FrameStats::default()
        };
        let mut t = FeatureTotals::default();
        t.add(&frame(3, None));
        t.add(&frame(2, Some(structmdc_mesh::EmptyReason::Collinear)));
        t.add(&frame(1, Some(structmdc_mesh::EmptyReason::Collinear)));
        assert_eq!(t.mesh.points_in, 6);
        assert_eq!(t.mesh.empty_reason, None);
        assert_eq!(t.empty_meshes, EmptyCounts { too_few_vertices: 0, collinear: 2 });
    }

    #[test]
    fn triplets_are_in_timestamp_order_within_sequences_and_skip_failed_frames() {
        // Listed out of order; numeric order differs from text order ("9.5" < "10.0").
        let jobs = vec![
            job("a", "10.0", Split::Train),
            job("a", "9.5", Split::Train),
            job("a", "11.0", Split::Train),
            job("a", "12.0", Split::Train),
            job("b", "1", Split::Train),
            job("b", "2", Split::Train),
            job("t", "5", Split::Test),
            job("t", "4", Split::Test),
        ];
        let ok = vec![Status::Prepared; jobs.len()];
        assert_eq!(triplets(&jobs, &ok, 1), vec!["a/9.5 a/10.0 a/11.0", "a/10.0 a/11.0 a/12.0"]);
        assert_eq!(triplets(&jobs, &ok, 2), Vec::<String>::new());
        assert_eq!(test_frames(&jobs, &ok), vec!["t/4", "t/5"]);
        let mut st = ok.clone();
        st[3] = Status::Failed; // a/12.0
        st[6] = Status::Failed; // t/5
        assert_eq!(triplets(&jobs, &st, 1), vec!["a/9.5 a/10.0 a/11.0"]);
        assert_eq!(test_frames(&jobs, &st), vec!["t/4"]);
    }

    #[test]
    fn config_hash_changes_with_the_config() {
        assert_eq!(config_hash(&json!({"a": 1})), config_hash(&json!({"a": 1})));
        assert_ne!(config_hash(&json!({"a": 1})), config_hash(&json!({"a": 2})));
        assert_eq!(config_hash(&json!({"a": 1})).len(), 64);
    }
}
