//! Scores the line detector against the synthetic generator's ground-truth line segments:
//! `cargo run --release -p structmdc-prepare --example line_recall_synth -- SYNTH_ROOT [DENSITY] [TOLERANCE_PX]`
//! where SYNTH_ROOT is a `cargo xtask synth-void --out` folder. Prints precision and recall per
//! sequence and overall, at a pixel tolerance (2 px by default).

use std::path::PathBuf;

use structmdc_detect::eval::read_gt_segments_json;
use structmdc_detect::{detect_features, evaluate_lines, DetectConfig};
use structmdc_features::{read_rgb, Split, VoidDataset};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let root = PathBuf::from(args.get(1).ok_or("usage: line_recall_synth SYNTH_ROOT [DENSITY] [TOLERANCE_PX]")?);
    let density: u32 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(150);
    let tol: f64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(2.0);
    let ds = VoidDataset::open(&root, density)?;
    let cfg = DetectConfig::default();
    let (mut tp, mut det, mut matched, mut gt, mut frames) = (0usize, 0usize, 0usize, 0usize, 0usize);
    for split in [Split::Train, Split::Test] {
        for s in ds.samples(split) {
            let img = read_rgb(&s.image)?;
            let gt_path = ds.density_dir().join("data").join(&s.sequence).join("gt_lines").join(format!("{}.json", s.timestamp));
            let truth = read_gt_segments_json(&gt_path)?;
            let d = detect_features(&img, &cfg)?;
            let sc = evaluate_lines(&d.segments, &truth, img.width(), img.height(), tol);
            tp += sc.true_positive_pixels;
            det += sc.detected_pixels;
            matched += sc.matched_gt_pixels;
            gt += sc.gt_pixels;
            frames += 1;
        }
    }
    println!(
        "{frames} frames, tolerance {tol} px: precision {:.3} ({tp}/{det} detected line pixels near a GT line), recall {:.3} ({matched}/{gt} GT line pixels near a detection)",
        tp as f64 / det.max(1) as f64,
        matched as f64 / gt.max(1) as f64
    );
    Ok(())
}
