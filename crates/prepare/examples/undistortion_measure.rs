//! What `prepare-void --undistort` buys on frames seen through a lens (docs/undistortion.md):
//! `cargo run -p structmdc-prepare --example undistortion_measure -- OUT_DIR [SEQUENCES] [FRAMES] [k1,k2,p1,p2[,k3]]`.
//!
//! Renders the same synthetic sequences twice at 640x480 (same seed: same scenes and poses),
//! through a pinhole and through the lens, and prepares three sets on one thread:
//! `pinhole` (no lens, the reference), `lens-raw` (the lens's frames as given) and `lens-undistorted`
//! (`undistort` with the true coefficients, 16 px crop). Every score is taken in the paper's
//! 608x448 crop of the pinhole frame (the raw sets' outputs shifted by the margin), against the
//! pinhole truth: what the rest of the pipeline assumes, since it back-projects with `K`.
//! - line recall / precision: pixels of the stored lines within 2 px of the true projected 3D
//!   segments (`gt_lines/`, the pinhole projection), `structmdc_detect::evaluate_lines`;
//! - mesh MAE (mm, per frame then averaged, 0.2-5 m): the prepared mesh depth against the pinhole
//!   ground truth, on pixels inside the mesh; also against each set's own ground truth (its own
//!   pixel grid), where the raw set's sketch is consistent with its own image.

use std::path::{Path, PathBuf};
use std::time::Instant;

use structmdc_detect::{evaluate_lines, Segment};
use structmdc_features::{read_depth_png, read_features_json, DepthMap, Distortion, VoidDataset};
use structmdc_metrics::{evaluate_image, MetricsConfig};
use structmdc_prepare::{prepare_void, PrepareVoidConfig, RunOptions, Undistort, AUTHORS_CROPPED_MARGIN};
use structmdc_synth::{generate_with, gt_lines_path, GenerateOptions, SynthConfig};

const TOLERANCE_PX: f64 = 2.0;

/// The `[m, w - m) x [m, h - m)` window of `d` (the raw sets' outputs, to the crop).
fn window(d: &DepthMap, m: u32) -> DepthMap {
    let (w, h) = (d.width - 2 * m, d.height - 2 * m);
    DepthMap::from_vec(w, h, (0..h).flat_map(|y| (0..w).map(move |x| d.get(x + m, y + m))).collect())
}

fn shifted(s: &[Segment], m: f64) -> Vec<Segment> {
    s.iter().map(|s| Segment::new(s.x_s - m, s.y_s - m, s.x_e - m, s.y_e - m)).collect()
}

#[derive(Default)]
struct Scores {
    frames: usize,
    matched: usize,
    gt: usize,
    true_positive: usize,
    detected: usize,
    lines: usize,
    mae_pinhole: f64,
    mae_own: f64,
    mae_common: f64,
    covered: f64,
    /// Per frame, the pixels the mesh covers (for the common-pixel MAE).
    masks: Vec<Vec<bool>>,
}

fn mae(pred: &DepthMap, gt: &DepthMap, mask: &[bool]) -> Option<f64> {
    evaluate_image(&pred.data, &gt.data, Some(mask), &MetricsConfig::VOID).ok()?.errors.map(|e| e.mae_mm)
}

/// Scores the prepared set `out` (cropped when `cropped`) against the pinhole set's truth; with
/// `common` (per frame), the mesh MAE on those pixels too.
fn score(out: &Path, cropped: bool, pinhole_root: &Path, common: Option<&[Vec<bool>]>) -> Result<Scores, Box<dyn std::error::Error>> {
    let m = AUTHORS_CROPPED_MARGIN;
    let ds = VoidDataset::open(pinhole_root, 150)?;
    let mut sc = Scores::default();
    let mut seen = std::collections::BTreeSet::new();
    for s in ds.train.iter().chain(&ds.test) {
        if !seen.insert((s.sequence.clone(), s.timestamp.clone())) {
            continue;
        }
        let f = |kind: &str, ext: &str| out.join(&s.sequence).join(kind).join(format!("{}.{ext}", s.timestamp));
        let truth = window(&read_depth_png(&s.ground_truth)?, m);
        let (w, h) = (truth.width, truth.height);
        let gt_lines: Vec<Segment> = read_features_json(gt_lines_path(&ds.density_dir(), &s.sequence, &s.timestamp))?
            .lines
            .iter()
            .map(|l| Segment::new(l.x_s, l.y_s, l.x_e, l.y_e))
            .collect();
        let ff = read_features_json(f("features", "json"))?;
        let mut lines: Vec<Segment> = ff.lines.iter().map(|l| Segment::new(l.x_s, l.y_s, l.x_e, l.y_e)).collect();
        let mut mesh = read_depth_png(f("mesh_depth", "png"))?;
        let mut own = read_depth_png(f("ground_truth", "png"))?;
        if !cropped {
            lines = shifted(&lines, f64::from(m));
            mesh = window(&mesh, m);
            own = window(&own, m);
        }
        let l = evaluate_lines(&lines, &shifted(&gt_lines, f64::from(m)), w, h, TOLERANCE_PX);
        sc.matched += l.matched_gt_pixels;
        sc.gt += l.gt_pixels;
        sc.true_positive += l.true_positive_pixels;
        sc.detected += l.detected_pixels;
        sc.lines += ff.lines.len();
        let covered: Vec<bool> = mesh.data.iter().map(|&z| z > 0.0).collect();
        sc.mae_pinhole += mae(&mesh, &truth, &covered).unwrap_or(f64::NAN);
        sc.mae_own += mae(&mesh, &own, &covered).unwrap_or(f64::NAN);
        if let Some(c) = common {
            sc.mae_common += mae(&mesh, &truth, &c[sc.frames]).unwrap_or(f64::NAN);
        }
        sc.covered += covered.iter().filter(|&&v| v).count() as f64 / covered.len() as f64;
        sc.masks.push(covered);
        sc.frames += 1;
    }
    Ok(sc)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = PathBuf::from(args.get(1).ok_or("usage: undistortion_measure OUT_DIR [SEQUENCES] [FRAMES] [k1,k2,p1,p2[,k3]]")?);
    let sequences: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(3);
    let frames: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(4);
    // A wide-angle webcam-like barrel lens (not VOID's: those are unknown here); about 23 px of
    // displacement at the 640x480 corners.
    let lens = args.get(4).map(|s| Distortion::parse(s)).transpose()?.unwrap_or(Distortion::new(-0.12, 0.04, 0.0005, -0.0005, 0.0));
    let t = Instant::now();
    let synth = |name: &str, distortion: Option<Distortion>| -> Result<PathBuf, Box<dyn std::error::Error>> {
        let out = dir.join(name);
        let cfg = SynthConfig { out: out.clone(), sequences, frames, seed: 3, distortion, ..SynthConfig::default() };
        generate_with(&cfg, &GenerateOptions { force: true })?;
        Ok(out)
    };
    let pinhole = synth("synth-pinhole", None)?;
    let lensed = synth("synth-lens", Some(lens))?;
    eprintln!("rendered 2 x {} frames in {:.0} s", sequences * frames, t.elapsed().as_secs_f64());
    let prep = |root: &Path, name: &str, undistort: Option<Undistort>| -> Result<PathBuf, Box<dyn std::error::Error>> {
        let out = dir.join(name);
        let cfg = PrepareVoidConfig {
            root: root.to_path_buf(),
            out: out.clone(),
            offset: 1,
            undistort,
            run: RunOptions { threads: Some(1), progress: false, force: true, ..RunOptions::default() },
            ..PrepareVoidConfig::default()
        };
        let r = prepare_void(&cfg)?;
        eprintln!("{name}: {} frames in {:.0} s", r.prepared, r.timing.total_s);
        Ok(out)
    };
    let sets = [
        ("pinhole", prep(&pinhole, "prepared-pinhole", None)?, false),
        ("lens-raw", prep(&lensed, "prepared-lens-raw", None)?, false),
        ("lens-undistorted", prep(&lensed, "prepared-lens-undistorted", Some(Undistort::new(lens)))?, true),
    ];
    println!(
        "lens {lens:?}; {} frames a set; scores in the 608x448 crop of the pinhole frame, lines at {TOLERANCE_PX} px",
        sequences * frames
    );
    println!(
        "| set | line recall | line precision | lines / frame | mesh MAE vs pinhole GT (mm) | on pixels all three cover (mm) | \
         vs own GT (mm) | mesh coverage |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    // First pass: each set's mesh pixels; the common ones are where all three have mesh depth.
    let first: Vec<Scores> = sets.iter().map(|(_, out, cropped)| score(out, *cropped, &pinhole, None)).collect::<Result<_, _>>()?;
    let common: Vec<Vec<bool>> =
        (0..first[0].masks.len()).map(|i| (0..first[0].masks[i].len()).map(|p| first.iter().all(|s| s.masks[i][p])).collect()).collect();
    for (name, out, cropped) in &sets {
        let s = score(out, *cropped, &pinhole, Some(&common))?;
        let n = s.frames.max(1) as f64;
        println!(
            "| {name} | {:.3} | {:.3} | {:.1} | {:.1} | {:.1} | {:.1} | {:.3} |",
            s.matched as f64 / s.gt.max(1) as f64,
            s.true_positive as f64 / s.detected.max(1) as f64,
            s.lines as f64 / n,
            s.mae_pinhole / n,
            s.mae_common / n,
            s.mae_own / n,
            s.covered / n
        );
    }
    eprintln!("total {:.0} s", t.elapsed().as_secs_f64());
    Ok(())
}
