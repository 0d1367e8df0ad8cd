//! `structmdc complete`: dense depth for users' own frames (one frame, or a folder of them).
//!
//! Input: an RGB image, its point and line features with depth (features JSON or CSV,
//! docs/features-format.md), `K.txt`, and a checkpoint folder (`config.json` + `model.safetensors`).
//! The checkpoint's variant decides the network input, computed from the features exactly as in
//! training (`structmdc_train::data::inference_input`).

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use structmdc_features::{
    atomic_write_bytes, read_features_csv, read_features_json, read_intrinsics, read_rgb, write_depth_exr,
    write_depth_png, write_rgb, DepthMap, FrameFeatures, Intrinsics, RgbImage,
};
use structmdc_models::{load_checkpoint, parse_device, DepthCompletionModel, ModelConfig, Variant};
use structmdc_train::data::{inference_input, InputSpec};
use tch::Device;

#[derive(clap::Args)]
pub struct CompleteArgs {
    /// RGB image (PNG), or a folder of them (then --features is a folder with <stem>.json|csv and --out a folder).
    #[arg(long)]
    image: PathBuf,
    /// Features JSON or CSV (docs/features-format.md), or a folder of them.
    #[arg(long)]
    features: PathBuf,
    /// K.txt (3x3); replaces the intrinsics of a features JSON; required for CSV features.
    #[arg(long)]
    intrinsics: PathBuf,
    /// Checkpoint folder (config.json + model.safetensors) or its .safetensors file.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Output depth PNG (16-bit, metres x 256), or a folder in folder mode.
    #[arg(long)]
    out: PathBuf,
    /// Fail unless the checkpoint is of this variant (P, P+L, P+L+M, P+L+M+R).
    #[arg(long, value_parser = crate::parse_variant)]
    variant: Option<Variant>,
    /// Also write depth as one-channel f32 EXR (<out>.exr).
    #[arg(long)]
    exr: bool,
    /// Also write depth as a float32 NumPy array (<out>.npy).
    #[arg(long)]
    npy: bool,
    /// Also write a preview: image | colour-mapped depth (<out>.preview.png).
    #[arg(long)]
    preview: bool,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    device: String,
}

struct Job {
    image: PathBuf,
    features: PathBuf,
    out: PathBuf,
}

fn jobs(a: &CompleteArgs) -> Result<Vec<Job>> {
    if !a.image.is_dir() {
        if !a.image.exists() {
            bail!("{}: no such image", a.image.display());
        }
        return Ok(vec![Job { image: a.image.clone(), features: a.features.clone(), out: a.out.clone() }]);
    }
    if !a.features.is_dir() {
        bail!("{}: --image is a folder, so --features must be a folder of <stem>.json or <stem>.csv", a.features.display());
    }
    let mut images: Vec<PathBuf> = std::fs::read_dir(&a.image)
        .with_context(|| format!("reading {}", a.image.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("png"))
        .collect();
    images.sort();
    let mut out = Vec::new();
    for image in images {
        let stem = image.file_stem().unwrap_or_default().to_string_lossy().into_owned();
        let json = a.features.join(format!("{stem}.json"));
        let csv = a.features.join(format!("{stem}.csv"));
        let features = if json.exists() { json } else { csv };
        out.push(Job { image, features, out: a.out.join(format!("{stem}.png")) });
    }
    if out.is_empty() {
        bail!("{}: no PNG images in the folder", a.image.display());
    }
    Ok(out)
}

/// Reads a frame's features (JSON or CSV) for an image of `w x h` with intrinsics `k`, and rejects
/// features that lie outside the image: they mean the features belong to another image size.
pub fn read_frame_features(path: &Path, w: u32, h: u32, k: Intrinsics) -> Result<FrameFeatures> {
    if !path.exists() {
        bail!("{}: no such features file", path.display());
    }
    let mut ff = match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => read_features_csv(path, w, h, k)?,
        _ => read_features_json(path)?,
    };
    if (ff.width, ff.height) != (w, h) {
        bail!("{}: features are for a {}x{} image, the image is {w}x{h}", path.display(), ff.width, ff.height);
    }
    ff.intrinsics = k;
    let inside = |x: f64, y: f64| x >= -0.5 && y >= -0.5 && x <= w as f64 - 0.5 && y <= h as f64 - 0.5;
    let outside = ff.points.iter().filter(|p| !inside(p.x, p.y)).count()
        + ff.lines.iter().filter(|l| !inside(l.x_s, l.y_s) || !inside(l.x_e, l.y_e)).count();
    if outside > 0 {
        bail!(
            "{}: {outside} of {} features lie outside the {w}x{h} image (wrong image, or features in another resolution)",
            path.display(),
            ff.len()
        );
    }
    if ff.is_empty() {
        bail!("{}: no features", path.display());
    }
    Ok(ff)
}

/// Runs the network of `cfg` on one frame; returns dense depth in metres.
pub fn predict(model: &DepthCompletionModel, cfg: &ModelConfig, img: &RgbImage, ff: &FrameFeatures, device: Device) -> Result<DepthMap> {
    let spec = InputSpec { variant: cfg.variant, mesh: Default::default(), fill_mode: Default::default() };
    let input = inference_input(img, ff, &ff.intrinsics, &spec)?;
    Ok(DepthMap::from_vec(input.width, input.height, input.predict(model, device)?))
}

/// A little-endian float32 `.npy` (format 1.0) of shape (h, w): written by hand, the header is one line.
fn npy_bytes(d: &DepthMap) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}", d.height, d.width);
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in &d.data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

fn with_suffix(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.file_stem().unwrap_or_default().to_string_lossy();
    out.with_file_name(format!("{stem}{suffix}"))
}

pub fn run(a: CompleteArgs) -> Result<()> {
    let device = parse_device(&a.device)?;
    let k = read_intrinsics(&a.intrinsics)?;
    let (_vs, cfg, model) = load_checkpoint(&a.checkpoint, device).with_context(|| format!("loading checkpoint {}", a.checkpoint.display()))?;
    if let Some(v) = a.variant {
        if v != cfg.variant {
            bail!("{}: checkpoint is of variant {}, but --variant {} was asked for", a.checkpoint.display(), cfg.variant.name(), v.name());
        }
    }
    let jobs = jobs(&a)?;
    eprintln!("complete: {} frame(s) with a {} checkpoint on {}", jobs.len(), cfg.variant.name(), a.device);
    let mut failures = Vec::new();
    for job in &jobs {
        let result = (|| -> Result<()> {
            let img = read_rgb(&job.image)?;
            let ff = read_frame_features(&job.features, img.width(), img.height(), k)?;
            let depth = predict(&model, &cfg, &img, &ff, device)?;
            write_depth_png(&job.out, &depth)?;
            if a.exr {
                write_depth_exr(&with_suffix(&job.out, ".exr"), &depth)?;
            }
            if a.npy {
                atomic_write_bytes(&with_suffix(&job.out, ".npy"), &npy_bytes(&depth))?;
            }
            if a.preview {
                let hi = depth.data.iter().cloned().fold(0.0f32, f32::max);
                let lo = depth.data.iter().cloned().filter(|&z| z > 0.0).fold(f32::INFINITY, f32::min);
                let cm = structmdc_synth::colormap_depth(&depth, lo.min(hi), hi);
                let mut sheet = RgbImage::new(img.width() * 2, img.height());
                image::imageops::replace(&mut sheet, &img, 0, 0);
                image::imageops::replace(&mut sheet, &cm, img.width() as i64, 0);
                write_rgb(&with_suffix(&job.out, ".preview.png"), &sheet)?;
            }
            eprintln!("complete: {} -> {}", job.image.display(), job.out.display());
            Ok(())
        })();
        if let Err(e) = result {
            eprintln!("complete: FAILED {}: {e:#}", job.image.display());
            failures.push(job.image.clone());
        }
    }
    if !failures.is_empty() {
        bail!("{} of {} frame(s) failed", failures.len(), jobs.len());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned_and_parsable() {
        let d = DepthMap::from_vec(3, 2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.5]);
        let b = npy_bytes(&d);
        assert_eq!(&b[..6], b"\x93NUMPY");
        let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        let header = std::str::from_utf8(&b[10..10 + hlen]).unwrap();
        assert!(header.contains("'shape': (2, 3)"));
        assert_eq!(b.len(), 10 + hlen + 6 * 4);
        let last = f32::from_le_bytes(b[b.len() - 4..].try_into().unwrap());
        assert_eq!(last, 6.5);
    }
}
