//! [`run_eval`]: the model rows and the classical rows over a split, then the output files.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use structmdc_features::layout::{FileKind, PreparedFrame};
use structmdc_features::{atomic_write, atomic_write_bytes, read_depth_png, read_features_json, read_rgb, DepthMap, FrameFeatures, Mask};
use structmdc_infer::{centre_ground_truth, InputSpec};
use structmdc_mesh::{build_mesh, build_point_delaunay, Mesh, MeshConfig};
use structmdc_metrics::{aggregate, evaluate_image, evaluate_split, ImageMetrics, MetricsAccumulator, MetricsConfig, RegionSplit};
use structmdc_models::{device_name, load_checkpoint, parse_device, weights_path};
use structmdc_raster::{correct_by_vertex_residual, fill_nearest, rasterize, FillMode};
use structmdc_train::data::{load_val_frame, PreparedData};
use structmdc_train::{latest_checkpoint, validation_subset};
use tch::Device;

use crate::config::{EvalConfig, EvalSplit, FigureSelect, RunCheckpoint, TableFormat};
use crate::error::{EvalError, Result};
use crate::figures::{slug, write_figure, FigureInputs};
use crate::report::{Coverage, EvalReport, FrameResult, HullSplit, MethodKind, MethodReport, Scaffold};
use crate::table::{paper_name, render_ablation_table, render_table};

/// The frames of a split: `test_frames.txt`, or the distinct middle frames of the training triplets.
pub fn split_frames(data: &PreparedData, split: EvalSplit) -> Vec<PreparedFrame> {
    match split {
        EvalSplit::Test => data.test_frames.clone(),
        EvalSplit::Train => {
            let mut seen = std::collections::HashSet::new();
            data.triplets.iter().map(|t| t.target.clone()).filter(|f| seen.insert(f.clone())).collect()
        }
    }
}

/// The frames to draw: named frames (which must be evaluated) and counts of evenly spaced ones.
pub fn figure_frames(frames: &[PreparedFrame], select: &[FigureSelect]) -> Result<Vec<PreparedFrame>> {
    let mut out: Vec<PreparedFrame> = Vec::new();
    for s in select {
        let add: Vec<PreparedFrame> = match s {
            FigureSelect::Count(n) => validation_subset(frames, Some(*n)).into_iter().take(*n).collect(),
            FigureSelect::Frame(name) => match frames.iter().find(|f| &f.to_string() == name) {
                Some(f) => vec![f.clone()],
                None => return Err(EvalError::Config(format!("figure frame {name:?} is not among the evaluated frames"))),
            },
        };
        for f in add {
            if !out.contains(&f) {
                out.push(f);
            }
        }
    }
    Ok(out)
}

/// A training run folder resolves to the checkpoint `which` picks; anything else is taken as given.
pub fn resolve_checkpoint(path: &Path, which: RunCheckpoint) -> Result<PathBuf> {
    if !path.join(structmdc_train::checkpoint::CHECKPOINTS_DIR).is_dir() {
        return Ok(path.to_path_buf());
    }
    match which {
        RunCheckpoint::Latest => {
            latest_checkpoint(path)?.ok_or_else(|| EvalError::data(path, "a training run folder without checkpoints/latest"))
        }
        RunCheckpoint::BestValidation => Ok(structmdc_train::best_validation_checkpoint(path)?
            .ok_or_else(|| EvalError::data(path.join(structmdc_train::VAL_LOG), "no validated step of this run has a saved checkpoint"))?
            .0),
        RunCheckpoint::BestMaeRmse => Ok(structmdc_train::best_mae_rmse_checkpoint(path)?
            .ok_or_else(|| {
                EvalError::data(
                    path.join(structmdc_train::VAL_LOG),
                    "no validated step of this run from its validation_start_step on has a saved checkpoint",
                )
            })?
            .0),
    }
}

/// Short label of a checkpoint: its folder name, with the run's name for `run/checkpoints/step-N`.
pub fn checkpoint_label(path: &Path) -> String {
    let dir = if path.extension().is_some_and(|e| e == "safetensors") { path.parent().unwrap_or(path) } else { path };
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| dir.display().to_string());
    let parent = dir.parent();
    // A training checkpoint's raw weights beside their average.
    let raw = if path.file_name().is_some_and(|f| f == structmdc_train::checkpoint::RAW_MODEL_FILE) { " raw" } else { "" };
    if parent.and_then(|p| p.file_name()).is_some_and(|n| n == "checkpoints") {
        if let Some(run) = parent.and_then(|p| p.parent()).and_then(|r| r.file_name()) {
            return format!("{}/{name}{raw}", run.to_string_lossy());
        }
    }
    format!("{name}{raw}")
}

/// A frame's features and ground truth, checked against each other's size.
fn read_frame(data: &PreparedData, f: &PreparedFrame) -> Result<(FrameFeatures, DepthMap)> {
    let fp = f.path(&data.root, FileKind::Features);
    let ff = read_features_json(&fp)?;
    let gp = f.path(&data.root, FileKind::GroundTruth);
    let gt = read_depth_png(&gp)?;
    if (ff.width, ff.height) != (gt.width, gt.height) {
        return Err(EvalError::data(
            &fp,
            format!("features are for {}x{}, the ground truth is {}x{}", ff.width, ff.height, gt.width, gt.height),
        ));
    }
    Ok((ff, gt))
}

fn score(pred: &[f32], gt: &DepthMap, mask: Option<&[bool]>, m: &MetricsConfig, gt_path: &Path) -> Result<ImageMetrics> {
    evaluate_image(pred, &gt.data, mask, m).map_err(|source| EvalError::Metrics { path: gt_path.to_path_buf(), source })
}

/// The pixels inside the hull of a frame's mesh: the coverage of its CDT sketch under the
/// evaluation's budget, mesh settings and fill mode (the classical CDT rows' covered pixels), so
/// every row of a frame is split by the same pixels whatever sketch its input was made with.
pub fn hull_of(ff: &FrameFeatures, cfg: &EvalConfig) -> Result<Mask> {
    Ok(rasterize(&eval_mesh(ff, cfg)?, ff.width, ff.height, cfg.fill_mode).mask)
}

/// The CDT mesh of a frame's features under the evaluation's budget and mesh settings (the
/// classical CDT rows', the hull's, the residual correction's).
fn eval_mesh(ff: &FrameFeatures, cfg: &EvalConfig) -> Result<Mesh> {
    let ff = structmdc_features::apply_budget(ff, &cfg.budget, true);
    Ok(build_mesh(&ff, &cfg.mesh)?)
}

/// A frame's result: `pred` scored on `mask` (all pixels if `None`), and split by `hull`; no
/// covered percentage (the classical rows set theirs).
#[allow(clippy::too_many_arguments)]
fn frame_result(
    frame: &PreparedFrame,
    pred: &[f32],
    gt: &DepthMap,
    mask: Option<&[bool]>,
    hull: &Mask,
    m: &MetricsConfig,
    gt_path: &Path,
    ms: f64,
) -> Result<FrameResult> {
    let im = score(pred, gt, mask, m, gt_path)?;
    let hull: RegionSplit =
        evaluate_split(pred, &gt.data, mask, &hull.data, m).map_err(|source| EvalError::Metrics { path: gt_path.to_path_buf(), source })?;
    Ok(FrameResult { frame: frame.to_string(), valid_pixels: im.valid_pixels, errors: im.errors, ms, covered_percent: None, hull })
}

struct Row {
    name: String,
    kind: MethodKind,
    per_frame: Vec<FrameResult>,
}

impl Row {
    fn finish(self) -> MethodReport {
        let mut acc = MetricsAccumulator::new();
        for r in &self.per_frame {
            acc.add(&ImageMetrics { valid_pixels: r.valid_pixels, errors: r.errors });
        }
        let n = self.per_frame.len().max(1) as f64;
        let ms_per_frame = self.per_frame.iter().map(|r| r.ms).sum::<f64>() / n;
        let cov: Vec<f64> = self.per_frame.iter().filter_map(|r| r.covered_percent).collect();
        let mean_covered_percent = (!cov.is_empty()).then(|| cov.iter().sum::<f64>() / cov.len() as f64);
        let share: Vec<f64> = self.per_frame.iter().filter_map(|r| r.hull.inside_percent()).collect();
        let hull = HullSplit {
            inside: aggregate(self.per_frame.iter().map(|r| &r.hull.inside)),
            outside: aggregate(self.per_frame.iter().map(|r| &r.hull.outside)),
            mean_inside_percent: (!share.is_empty()).then(|| share.iter().sum::<f64>() / share.len() as f64),
        };
        MethodReport {
            slug: slug(&self.name),
            name: self.name,
            kind: self.kind,
            metrics: acc.finish(),
            ms_per_frame,
            mean_covered_percent,
            hull,
            per_frame: self.per_frame,
        }
    }
}

/// The classical rows' scaffolds and fill modes, and their names.
pub const CLASSICAL: [(Scaffold, FillMode, &str); 3] = [
    (Scaffold::PointDelaunay, FillMode::Plane, "Delaunay of points, plane"),
    (Scaffold::Cdt, FillMode::Plane, "CDT, plane"),
    (Scaffold::Cdt, FillMode::ImageLinear, "CDT, image-linear"),
];

/// The name of a classical row.
pub fn classical_name(base: &str, coverage: Coverage) -> String {
    match coverage {
        Coverage::Covered => format!("{base} [covered pixels]"),
        Coverage::All => format!("{base} [all pixels, 0 outside]"),
        Coverage::Filled => format!("{base} + nearest fill [all pixels]"),
    }
}

fn mesh_of(scaffold: Scaffold, ff: &FrameFeatures, cfg: &MeshConfig) -> Result<Mesh> {
    Ok(match scaffold {
        Scaffold::PointDelaunay => build_point_delaunay(ff, cfg)?,
        Scaffold::Cdt => build_mesh(ff, cfg)?,
    })
}

fn classical_rows(
    data: &PreparedData,
    frames: &[PreparedFrame],
    cfg: &EvalConfig,
    m: &MetricsConfig,
    bar: &ProgressBar,
) -> Result<Vec<Row>> {
    bar.set_message("classical rows");
    let mut rows: Vec<Row> = Vec::new();
    for (scaffold, fill_mode, base) in CLASSICAL {
        for coverage in [Coverage::Covered, Coverage::All, Coverage::Filled] {
            rows.push(Row {
                name: classical_name(base, coverage),
                kind: MethodKind::Classical { scaffold, fill_mode, coverage },
                per_frame: Vec::new(),
            });
        }
    }
    for f in frames {
        let (ff, gt) = read_frame(data, f)?;
        let hull = hull_of(&ff, cfg)?;
        // The mesh P+L+M and Struct-MDC are given: the budgeted points and lines.
        let ff = structmdc_features::apply_budget(&ff, &cfg.budget, true);
        let gt = centre_ground_truth(gt, cfg.crop_margin);
        let gp = f.path(&data.root, FileKind::GroundTruth);
        for (k, (scaffold, mode, _)) in CLASSICAL.iter().enumerate() {
            let start = Instant::now();
            let mesh = mesh_of(*scaffold, &ff, &cfg.mesh)?;
            let md = rasterize(&mesh, ff.width, ff.height, *mode);
            let ms = start.elapsed().as_secs_f64() * 1e3;
            let result = |pred: &[f32], mask: Option<&[bool]>| frame_result(f, pred, &gt, mask, &hull, m, &gp, ms);
            let covered = result(&md.depth.data, Some(&md.mask.data))?;
            let all = result(&md.depth.data, None)?;
            let filled = result(&fill_nearest(&md.depth, &md.mask).data, None)?;
            let pct = (all.valid_pixels > 0).then(|| 100.0 * covered.valid_pixels as f64 / all.valid_pixels as f64);
            for (r, fr) in [(3 * k, covered), (3 * k + 1, all), (3 * k + 2, filled)] {
                rows[r].per_frame.push(FrameResult { covered_percent: pct, ..fr });
            }
        }
        bar.inc(1);
    }
    Ok(rows)
}

/// Runs one checkpoint over the frames; keeps the predictions of `keep` frames. With
/// `cfg.cdt_residual`, also the row of its corrected predictions.
#[allow(clippy::too_many_arguments)]
fn model_row(
    data: &PreparedData,
    frames: &[PreparedFrame],
    checkpoint: &Path,
    cfg: &EvalConfig,
    m: &MetricsConfig,
    device: Device,
    keep: &[PreparedFrame],
    kept: &mut HashMap<PreparedFrame, Vec<(String, DepthMap)>>,
    bar: &ProgressBar,
) -> Result<(Row, Option<Row>)> {
    let path = resolve_checkpoint(checkpoint, cfg.run_checkpoint)?;
    let (_vs, model_cfg, model) = load_checkpoint(&path, device).map_err(|e| EvalError::model(&path, e))?;
    // A training checkpoint records the sketch settings its inputs were made with.
    let dir = weights_path(&path).map_err(|e| EvalError::model(&path, e))?.parent().map(Path::to_path_buf).unwrap_or_default();
    let variant = model_cfg.variant;
    let (mut spec, step) = InputSpec::for_checkpoint(&dir, variant)?;
    if step.is_none() {
        // Not a training checkpoint: the evaluation's own sketch settings.
        spec.mesh = cfg.mesh;
        spec.fill_mode = cfg.fill_mode;
    }
    let name = format!("{} [{}]", paper_name(variant), checkpoint_label(&path));
    let corrected_name = format!("{} + CDT residual [{}]", paper_name(variant), checkpoint_label(&path));
    bar.set_message(name.clone());
    let mut per_frame = Vec::new();
    let mut corrected_per_frame = Vec::new();
    let mut warmed = false;
    for f in frames {
        let mut v = load_val_frame(data, f, &spec)?;
        v.ground_truth = centre_ground_truth(v.ground_truth, cfg.crop_margin);
        let forward = || v.input.predict_centre(cfg.crop_margin, &model, device).map_err(|e| EvalError::model(&path, e));
        if !warmed {
            // One untimed forward: the first call pays for allocation and kernel selection.
            forward()?;
            warmed = true;
        }
        let start = Instant::now();
        let pred = forward()?;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let ff = read_features_json(f.path(&data.root, FileKind::Features))?;
        let mesh = eval_mesh(&ff, cfg)?;
        let hull = rasterize(&mesh, ff.width, ff.height, cfg.fill_mode).mask;
        let gp = f.path(&data.root, FileKind::GroundTruth);
        per_frame.push(frame_result(f, &pred, &v.ground_truth, None, &hull, m, &gp, ms)?);
        let pred = DepthMap::from_vec(v.input.width, v.input.height, pred);
        if cfg.cdt_residual {
            let mut corrected = pred.clone();
            correct_by_vertex_residual(&mut corrected, &mesh);
            corrected_per_frame.push(frame_result(f, &corrected.data, &v.ground_truth, None, &hull, m, &gp, ms)?);
            if keep.contains(f) {
                kept.entry(f.clone()).or_default().push((corrected_name.clone(), corrected));
            }
        }
        if keep.contains(f) {
            kept.entry(f.clone()).or_default().push((name.clone(), pred));
        }
        bar.inc(1);
    }
    let kind = |cdt_residual| MethodKind::Model { variant, checkpoint: path.clone(), step, fill_mode: spec.fill_mode, cdt_residual };
    let corrected = cfg.cdt_residual.then(|| Row { name: corrected_name, kind: kind(true), per_frame: corrected_per_frame });
    Ok((Row { name, kind: kind(false), per_frame }, corrected))
}

/// `base`, or `base #2`, `base #3`, ... when a row of `rows` has that name already.
fn unique_name(rows: &[Row], base: &str) -> String {
    let mut name = base.to_string();
    let mut n = 2;
    while rows.iter().any(|r| r.name == name) {
        name = format!("{base} #{n}");
        n += 1;
    }
    name
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|source| EvalError::Json { path: path.to_path_buf(), source })?;
    Ok(atomic_write_bytes(path, (text + "\n").as_bytes())?)
}

/// Evaluates every checkpoint's variant and (with `classical`) the classical rows on the split,
/// at the full prepared image size, without gradients. With `out`, writes
/// `per_frame/<method-slug>.jsonl` (one [`FrameResult`] a line), `summary.json` (the report),
/// `table.md`, `table.tex`, `ablation.md` and `ablation.tex` (when model rows exist) and
/// `figures/` (see [`crate::figures`]).
pub fn run_eval(cfg: &EvalConfig) -> Result<EvalReport> {
    let start = Instant::now();
    cfg.validate()?;
    if let Some(out) = &cfg.out {
        let mut inputs: Vec<(&str, &Path)> = vec![("prepared data", cfg.data.as_path())];
        inputs.extend(cfg.checkpoints.iter().map(|c| ("checkpoint", c.as_path())));
        structmdc_features::refuse_output_over_inputs(out, &inputs).map_err(|e| EvalError::Config(e.to_string()))?;
    }
    let metrics = MetricsConfig { min_depth_m: cfg.min_depth, max_depth_m: cfg.max_depth, ..MetricsConfig::default() };
    metrics.validate().map_err(|e| EvalError::Config(e.to_string()))?;
    let device = parse_device(&cfg.device).map_err(|e| EvalError::Config(e.to_string()))?;
    if let Some(t) = cfg.threads {
        tch::set_num_threads(t as i32);
    }
    let data = PreparedData::open(&cfg.data)?;
    let mut all = split_frames(&data, cfg.split);
    if !cfg.sequences.is_empty() {
        if let Some(s) = cfg.sequences.iter().find(|s| !all.iter().any(|f| &f.sequence == *s)) {
            return Err(EvalError::data(&cfg.data, format!("the {} split has no frames of sequence {s:?}", cfg.split)));
        }
        all.retain(|f| cfg.sequences.contains(&f.sequence));
    }
    let frames = validation_subset(&all, cfg.limit);
    if frames.is_empty() {
        return Err(EvalError::data(&cfg.data, format!("the {} split has no frames", cfg.split)));
    }
    let figure_refs = figure_frames(&frames, &cfg.figures)?;
    let mut kept: HashMap<PreparedFrame, Vec<(String, DepthMap)>> = HashMap::new();
    let mut rows = Vec::new();
    let passes = cfg.checkpoints.len() + cfg.classical as usize;
    let bar = if cfg.progress { ProgressBar::new((passes * frames.len()) as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} frames {per_sec} eta {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // The corrected rows follow all plain model rows, so that model row i is checkpoint i.
    let mut corrected_rows = Vec::new();
    for ckpt in &cfg.checkpoints {
        let (mut row, corrected) = model_row(&data, &frames, ckpt, cfg, &metrics, device, &figure_refs, &mut kept, &bar)?;
        corrected_rows.extend(corrected);
        // Two checkpoints with one label keep distinct names (and files).
        let base = row.name.clone();
        row.name = unique_name(&rows, &base);
        if row.name != base {
            for preds in kept.values_mut() {
                if let Some(last) = preds.last_mut().filter(|p| p.0 == base) {
                    last.0 = row.name.clone();
                }
            }
        }
        rows.push(row);
    }
    for mut row in corrected_rows {
        row.name = unique_name(&rows, &row.name);
        rows.push(row);
    }
    if cfg.classical {
        rows.extend(classical_rows(&data, &frames, cfg, &metrics, &bar)?);
    }
    bar.finish_and_clear();
    let methods: Vec<MethodReport> = rows.into_iter().map(Row::finish).collect();
    let (fw, fh) = read_frame(&data, &frames[0]).map(|(ff, _)| (ff.width, ff.height))?;
    let mut report = EvalReport {
        data: cfg.data.clone(),
        split: cfg.split,
        frames: frames.iter().map(|f| f.to_string()).collect(),
        image_size: [fw, fh],
        device: device_name(device),
        metrics,
        methods,
        figures: Vec::new(),
        files: Vec::new(),
        seconds: 0.0,
    };
    if let Some(out) = &cfg.out {
        write_outputs(&data, cfg, out, &figure_refs, &kept, &mut report)?;
        report.seconds = start.elapsed().as_secs_f64();
        write_json(&out.join("summary.json"), &report)?;
    } else {
        report.seconds = start.elapsed().as_secs_f64();
    }
    Ok(report)
}

/// The model row with the lowest mean MAE (ties: the first).
pub fn best_model(report: &EvalReport) -> Option<&MethodReport> {
    report
        .methods
        .iter()
        .filter(|m| m.variant().is_some())
        .filter_map(|m| m.metrics.mean.map(|e| (m, e.mae_mm)))
        .fold(None, |best: Option<(&MethodReport, f64)>, (m, v)| match best {
            Some((_, b)) if b <= v => best,
            _ => Some((m, v)),
        })
        .map(|(m, _)| m)
}

fn write_outputs(
    data: &PreparedData,
    cfg: &EvalConfig,
    out: &Path,
    figure_refs: &[PreparedFrame],
    kept: &HashMap<PreparedFrame, Vec<(String, DepthMap)>>,
    report: &mut EvalReport,
) -> Result<()> {
    let mut files = Vec::new();
    for m in &report.methods {
        let path = out.join("per_frame").join(format!("{}.jsonl", m.slug));
        atomic_write(&path, |w| {
            for r in &m.per_frame {
                let line = serde_json::to_string(r).map_err(std::io::Error::other)?;
                writeln!(w, "{line}")?;
            }
            Ok(())
        })?;
        files.push(path);
    }
    for (name, format) in [("table.md", TableFormat::Md), ("table.tex", TableFormat::Latex)] {
        let path = out.join(name);
        atomic_write_bytes(&path, render_table(report, format).as_bytes())?;
        files.push(path);
    }
    for (name, format) in [("ablation.md", TableFormat::Md), ("ablation.tex", TableFormat::Latex)] {
        if let Some(t) = render_ablation_table(report, format) {
            let path = out.join(name);
            atomic_write_bytes(&path, t.as_bytes())?;
            files.push(path);
        }
    }
    let best = best_model(report).map(|m| m.name.clone());
    let fig_dir = out.join("figures");
    for f in figure_refs {
        let (ff, gt) = read_frame(data, f)?;
        let image = read_rgb(f.path(&data.root, FileKind::Image))?;
        let k = data.intrinsics(&f.sequence).ok_or_else(|| EvalError::data(&data.root, format!("no K.txt for {}", f.sequence)))?;
        let mesh = build_mesh(&ff, &cfg.mesh)?;
        let md = rasterize(&mesh, ff.width, ff.height, cfg.fill_mode);
        let predictions = kept.get(f).cloned().unwrap_or_default();
        let best_idx = best.as_ref().and_then(|b| predictions.iter().position(|(n, _)| n == b));
        let name = f.to_string();
        let fig = write_figure(
            &fig_dir,
            &FigureInputs {
                frame: &name,
                image: &image,
                features: &ff,
                intrinsics: k,
                mesh: &mesh,
                mesh_depth: &md.depth,
                ground_truth: &gt,
                predictions: &predictions,
                best: best_idx,
                min_depth: cfg.min_depth,
                max_depth: cfg.max_depth,
            },
            cfg.ply_format,
        )?;
        files.push(fig.grid.clone());
        files.extend(fig.point_clouds.iter().map(|p| p.path.clone()));
        report.figures.push(fig);
    }
    files.push(out.join("summary.json"));
    report.files = files;
    Ok(())
}

#[cfg(test)]
mod tests {
    use structmdc_features::{Intrinsics, PointFeature};

    use super::*;

    #[test]
    fn hull_split_of_a_mesh_covering_a_known_rectangle() {
        // Four points around the pixel centres x in 11..=19, y in 6..=9 (36 of 32x16 pixels; the
        // corners are off the pixel grid, so no centre lies on an edge), plus the points' own
        // pixels, which the sketch draws too: 40 pixels.
        let (w, h) = (32u32, 16u32);
        let mut ff = FrameFeatures::new(w, h, Intrinsics { fx: 30.0, fy: 30.0, cx: 15.5, cy: 7.5 });
        for (u, v) in [(10.3, 5.3), (19.7, 5.3), (10.3, 9.7), (19.7, 9.7)] {
            ff.points.push(PointFeature::new(u, v, 2.0));
        }
        let cfg = EvalConfig::default();
        let hull = hull_of(&ff, &cfg).unwrap();
        let in_rect = |i: usize| {
            let (x, y) = (i as u32 % w, i as u32 / w);
            ((11..=19).contains(&x) && (6..=9).contains(&y)) || ([10, 20].contains(&x) && [5, 10].contains(&y))
        };
        assert_eq!(hull.data, (0..(w * h) as usize).map(in_rect).collect::<Vec<_>>());

        // Ground truth 2 m everywhere; the prediction errs by `inside` m in the hull, -0.5 m out.
        let gt = DepthMap::from_vec(w, h, vec![2.0; (w * h) as usize]);
        let frame = |inside: f32| {
            let pred: Vec<f32> = (0..(w * h) as usize).map(|i| if in_rect(i) { 2.0 + inside } else { 1.5 }).collect();
            let f = PreparedFrame::new("s", "0");
            frame_result(&f, &pred, &gt, None, &hull, &MetricsConfig::default(), Path::new("gt.png"), 1.0).unwrap()
        };
        let r = frame(0.125);
        assert_eq!((r.hull.inside.valid_pixels, r.hull.outside.valid_pixels, r.valid_pixels), (40, 472, 512));
        assert_eq!(r.hull.inside.errors.unwrap().mae_mm, 125.0);
        assert_eq!(r.hull.outside.errors.unwrap().mae_mm, 500.0);
        assert_eq!(r.hull.inside_percent(), Some(100.0 * 40.0 / 512.0));
        assert_eq!(r.errors.unwrap().mae_mm, (40.0 * 125.0 + 472.0 * 500.0) / 512.0);

        // The row's means are over images, as its MAE: (125 + 375) / 2 inside, 500 outside.
        let row = Row {
            name: "r".into(),
            kind: MethodKind::Classical { scaffold: Scaffold::Cdt, fill_mode: FillMode::Plane, coverage: Coverage::All },
            per_frame: vec![r, frame(0.375)],
        }
        .finish();
        assert_eq!(row.hull.inside.mean.unwrap().mae_mm, 250.0);
        assert_eq!(row.hull.outside.mean.unwrap().mae_mm, 500.0);
        assert_eq!(row.hull.mean_inside_percent, Some(7.8125));
        assert_eq!(row.hull.inside.images, 2);
    }
}
