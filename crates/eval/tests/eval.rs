//! End-to-end evaluation on a hand-written prepared layout whose ground truth is a known slanted
//! plane: classical rows checked against explicit per-pixel loops, and tiny real checkpoints of two
//! variants through tables, figures and point clouds.

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use structmdc_eval::*;
use structmdc_features::{
    read_depth_png, read_features_json, write_depth_png, write_features_json, write_intrinsics, write_rgb, DepthMap, FrameFeatures,
    Intrinsics, LineFeature, PointFeature,
};
use structmdc_mesh::{build_mesh, MeshConfig};
use structmdc_models::{save_checkpoint, DepthCompletionModel, ModelConfig, Variant};
use structmdc_raster::{rasterize, FillMode};
use tch::nn::VarStore;

const W: u32 = 96;
const H: u32 = 64;
const K: Intrinsics = Intrinsics { fx: 80.0, fy: 80.0, cx: 47.5, cy: 31.5 };

/// Depth of the plane `0.3 x - 0.2 y + z = d` seen through `K` at pixel `(u, v)`.
fn plane_depth(d: f64, u: f64, v: f64) -> f64 {
    d / (0.3 * (u - K.cx) / K.fx - 0.2 * (v - K.cy) / K.fy + 1.0)
}

/// One sequence `s0` of three frames (planes at d = 2.0, 2.5, 3.0), all in the test list, one
/// training triplet. Ground truth has holes (0) and a far pixel (6 m) the range filter drops.
fn prepared(dir: &Path) -> PathBuf {
    let root = dir.join("prepared");
    let seq = root.join("s0");
    write_intrinsics(seq.join("K.txt"), &K).unwrap();
    for (i, d) in [2.0, 2.5, 3.0].into_iter().enumerate() {
        let ts = format!("00{i}");
        let mut gt = DepthMap::zeros(W, H);
        for y in 0..H {
            for x in 0..W {
                gt.set(x, y, plane_depth(d, x as f64, y as f64) as f32);
            }
        }
        gt.set(3, 3, 0.0);
        gt.set(50, 40, 0.0);
        gt.set(4, 60, 6.0);
        write_depth_png(seq.join("ground_truth").join(format!("{ts}.png")), &gt).unwrap();
        let img = RgbImage::from_fn(W, H, |x, y| Rgb([(x * 2) as u8, (y * 3) as u8, ((x * y + 40 * i as u32) % 251) as u8]));
        write_rgb(seq.join("image").join(format!("{ts}.png")), &img).unwrap();
        let mut ff = FrameFeatures::new(W, H, K);
        for (u, v) in [(10.0, 8.0), (85.0, 9.0), (12.0, 55.0), (86.0, 56.0), (48.0, 30.0), (30.0, 20.0), (62.0, 44.0), (40.0, 50.0)] {
            ff.points.push(PointFeature::new(u, v, plane_depth(d, u, v)));
        }
        let (a, b) = ((18.0, 40.0), (75.0, 16.0));
        ff.lines.push(LineFeature::new(
            PointFeature::new(a.0, a.1, plane_depth(d, a.0, a.1)),
            PointFeature::new(b.0, b.1, plane_depth(d, b.0, b.1)),
        ));
        write_features_json(seq.join("features").join(format!("{ts}.json")), &ff).unwrap();
    }
    std::fs::write(root.join("test_frames.txt"), "s0/000\ns0/001\ns0/002\n").unwrap();
    std::fs::write(root.join("train_triplets.txt"), "s0/000 s0/001 s0/002\n").unwrap();
    root
}

fn per_frame(out: &Path, slug: &str) -> Vec<FrameResult> {
    let text = std::fs::read_to_string(out.join("per_frame").join(format!("{slug}.jsonl"))).unwrap();
    text.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-300)
}

#[test]
fn classical_rows_match_a_hand_computed_frame() {
    let dir = tempfile::tempdir().unwrap();
    let data = prepared(dir.path());
    let out = dir.path().join("eval");
    let cfg = EvalConfig { data: data.clone(), out: Some(out.clone()), ..EvalConfig::default() };
    let report = run_eval(&cfg).unwrap();
    assert_eq!(report.frames, ["s0/000", "s0/001", "s0/002"]);
    assert_eq!(report.image_size, [W, H]);
    assert_eq!(report.methods.len(), 9, "3 scaffolds x covered, all with 0 outside, all with the nearest fill");

    // Hand check of s0/001, CDT plane: explicit loops over the pixels.
    let gt = read_depth_png(data.join("s0/ground_truth/001.png")).unwrap();
    let ff = read_features_json(data.join("s0/features/001.json")).unwrap();
    let md = rasterize(&build_mesh(&ff, &MeshConfig::default()).unwrap(), W, H, FillMode::Plane);
    let (mut sum_cov, mut n_cov, mut sum_all, mut n_all) = (0.0f64, 0u64, 0.0f64, 0u64);
    let mut sum_out = 0.0f64;
    for y in 0..H {
        for x in 0..W {
            let g = gt.get(x, y);
            if !(g > 0.2 && g < 5.0) {
                continue;
            }
            let p = md.depth.get(x, y) as f64;
            let e = (p - g as f64).abs();
            sum_all += e;
            n_all += 1;
            if md.mask.get(x, y) {
                sum_cov += e;
                n_cov += 1;
            } else {
                sum_out += e;
            }
        }
    }
    let mae_cov = 1000.0 * sum_cov / n_cov as f64;
    let mae_all = 1000.0 * sum_all / n_all as f64;
    // Holes and the far pixel are out: 3 of W*H.
    assert_eq!(n_all, (W * H) as u64 - 3);
    let cov = report.method(&classical_name("CDT, plane", Coverage::Covered)).unwrap();
    let all = report.method(&classical_name("CDT, plane", Coverage::All)).unwrap();
    let from_file = per_frame(&out, &cov.slug);
    assert_eq!(from_file.len(), 3);
    assert_eq!(from_file[1].frame, "s0/001");
    assert_eq!(from_file[1].valid_pixels, n_cov);
    assert!(rel_close(from_file[1].errors.unwrap().mae_mm, mae_cov, 1e-9), "{:?} vs {mae_cov}", from_file[1]);
    let from_file_all = per_frame(&out, &all.slug);
    assert_eq!(from_file_all[1].valid_pixels, n_all);
    assert!(rel_close(from_file_all[1].errors.unwrap().mae_mm, mae_all, 1e-9));
    let pct = 100.0 * n_cov as f64 / n_all as f64;
    assert!(rel_close(from_file[1].covered_percent.unwrap(), pct, 1e-12));
    // Where the error is: this mesh is the frame's hull. Its covered row lies wholly inside; the
    // row with 0 outside errs there by the ground truth itself.
    let hull = from_file[1].hull;
    assert_eq!((hull.inside.valid_pixels, hull.outside.valid_pixels, hull.outside.errors), (n_cov, 0, None));
    assert!(rel_close(hull.inside.errors.unwrap().mae_mm, mae_cov, 1e-9));
    assert_eq!(hull.inside_percent(), Some(100.0));
    let hull_all = from_file_all[1].hull;
    assert_eq!((hull_all.inside.valid_pixels, hull_all.outside.valid_pixels), (n_cov, n_all - n_cov));
    assert!(rel_close(hull_all.inside.errors.unwrap().mae_mm, mae_cov, 1e-9));
    assert!(rel_close(hull_all.outside.errors.unwrap().mae_mm, 1000.0 * sum_out / (n_all - n_cov) as f64, 1e-9));
    assert!(rel_close(hull_all.inside_percent().unwrap(), pct, 1e-12));
    assert!(rel_close(all.hull.mean_inside_percent.unwrap(), all.mean_covered_percent.unwrap(), 1e-12));
    let inside_mean: f64 = from_file_all.iter().map(|r| r.hull.inside.errors.unwrap().mae_mm).sum::<f64>() / 3.0;
    assert!(rel_close(all.hull.inside.mean.unwrap().mae_mm, inside_mean, 1e-12));
    // The aggregate is the image-weighted mean of the per-frame values.
    let mean: f64 = from_file.iter().map(|r| r.errors.unwrap().mae_mm).sum::<f64>() / 3.0;
    assert!(rel_close(cov.metrics.mean.unwrap().mae_mm, mean, 1e-12));
    // The JSON lines hold the report's values (serde_json's float parsing may round the last bit).
    for (a, b) in cov.per_frame.iter().zip(&from_file) {
        assert_eq!((&a.frame, a.valid_pixels), (&b.frame, b.valid_pixels));
        assert!(rel_close(a.errors.unwrap().rmse_mm, b.errors.unwrap().rmse_mm, 1e-14));
    }

    // What the rows say about the plane: the perspective-correct fill is exact up to the
    // ground truth's 1/256 m quantisation; z linear in pixels is not; the hull misses pixels.
    let mae = |name: &str, c| report.method(&classical_name(name, c)).unwrap().metrics.mean.unwrap().mae_mm;
    assert!(mae("CDT, plane", Coverage::Covered) < 2.5, "{}", mae("CDT, plane", Coverage::Covered));
    assert!(mae("Delaunay of points, plane", Coverage::Covered) < 2.5);
    assert!(mae("CDT, image-linear", Coverage::Covered) > 2.0 * mae("CDT, plane", Coverage::Covered));
    assert!(mae("CDT, plane", Coverage::All) > 10.0 * mae("CDT, plane", Coverage::Covered));
    // The dense classical row: scored on every pixel, far better than 0 outside the hull, and no
    // better than the mesh on the pixels it covers (outside the hull it only extrapolates).
    let filled = report.method(&classical_name("CDT, plane", Coverage::Filled)).unwrap();
    assert_eq!(filled.metrics.total_valid_pixels, all.metrics.total_valid_pixels);
    assert!(mae("CDT, plane", Coverage::Filled) < 0.5 * mae("CDT, plane", Coverage::All));
    assert!(mae("CDT, plane", Coverage::Filled) > mae("CDT, plane", Coverage::Covered));
    assert!(cov.mean_covered_percent.unwrap() > 50.0 && cov.mean_covered_percent.unwrap() < 100.0);
    for m in &report.methods {
        assert!(m.ms_per_frame > 0.0, "{}", m.name);
    }

    // Tables and files.
    let md_table = render_table(&report, TableFormat::Md);
    let tex = render_table(&report, TableFormat::Latex);
    for m in &report.methods {
        assert!(md_table.contains(&m.name), "{md_table}");
        assert!(tex.contains(&m.name), "{tex}");
    }
    assert!(md_table.starts_with(
        "| Method | MAE [mm] | RMSE [mm] | δ<1.05 [%] | δ<1.10 [%] | δ<1.25³ [%] | iMAE [1/km] | iRMSE [1/km] | MAE in hull [mm] | \
         MAE outside hull [mm] | in hull [%] | ms/frame |"
    ));
    // The covered row has no pixel outside the hull.
    let cov_line = md_table.lines().find(|l| l.starts_with(&format!("| {} |", cov.name))).unwrap();
    assert!(cov_line.contains(&format!(" {:.3} | n/a | 100.0 |", cov.hull.inside.mean.unwrap().mae_mm)), "{cov_line}");
    assert_eq!(md_table.lines().filter(|l| l.starts_with('|')).count(), 2 + 9);
    assert!(tex.contains("\\begin{tabular}{lccccccccccc}") && tex.contains("MAE in hull [mm] & MAE outside hull [mm] & in hull [\\%]"));
    assert!(tex.matches("\\textbf{").count() >= 9);
    assert!(render_ablation_table(&report, TableFormat::Md).is_none());
    assert_eq!(std::fs::read_to_string(out.join("table.md")).unwrap(), md_table);
    assert!(!out.join("ablation.md").exists());
    let summary: EvalReport = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary.methods.len(), 9);
    assert_eq!(summary.methods[2].metrics, report.methods[2].metrics);
    for f in &report.files {
        assert!(f.exists(), "{}", f.display());
    }

    // Train split = middle frames of the triplets; limit picks evenly spaced frames.
    let r = run_eval(&EvalConfig { data: data.clone(), split: EvalSplit::Train, ..EvalConfig::default() }).unwrap();
    assert_eq!(r.frames, ["s0/001"]);
    assert!(rel_close(r.method(&classical_name("CDT, plane", Coverage::Covered)).unwrap().metrics.mean.unwrap().mae_mm, mae_cov, 1e-12));
    let r = run_eval(&EvalConfig { data, limit: Some(2), ..EvalConfig::default() }).unwrap();
    assert_eq!(r.frames, ["s0/000", "s0/001"]);
}

fn tiny_checkpoint(path: &Path, variant: Variant, seed: i64) {
    let _seeded = structmdc_models::seed_generator(seed);
    let vs = VarStore::new(tch::Device::Cpu);
    let cfg = ModelConfig::tiny(variant);
    let _model = DepthCompletionModel::new(&vs.root(), &cfg);
    save_checkpoint(path, &vs, &cfg).unwrap();
}

#[test]
fn two_variants_tables_figures_and_point_clouds() {
    let dir = tempfile::tempdir().unwrap();
    let data = prepared(dir.path());
    let p = dir.path().join("p");
    tiny_checkpoint(&p, Variant::P, 1);
    // A training-run folder: resolved through checkpoints/latest.
    let run = dir.path().join("run_plmr");
    tiny_checkpoint(&run.join("checkpoints/step-0"), Variant::PLMR, 2);
    std::fs::write(run.join("checkpoints/latest"), "step-0\n").unwrap();
    let out = dir.path().join("eval");
    let cfg = EvalConfig {
        data: data.clone(),
        checkpoints: vec![run.clone(), p.clone()],
        out: Some(out.clone()),
        figures: vec!["1".parse().unwrap(), "s0/002".parse().unwrap()],
        ..EvalConfig::default()
    };
    let report = run_eval(&cfg).unwrap();
    assert_eq!(report.methods.len(), 11);
    let names: Vec<&str> = report.methods.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names[0], "P+L+M+R (Struct-MDC) [run_plmr/step-0]");
    assert_eq!(names[1], "P (KBNet) [p]");
    for m in &report.methods[..2] {
        let e = m.metrics.mean.unwrap();
        assert!(e.mae_mm.is_finite() && e.mae_mm > 0.0);
        assert!(m.ms_per_frame > 0.0);
        assert_eq!(m.metrics.total_valid_pixels, 3 * ((W * H) as u64 - 3));
        assert_eq!(per_frame(&out, &m.slug).len(), 3);
        // Every pixel scored is inside the hull or outside it, the hull the classical CDT rows'.
        let cdt = report.method(&classical_name("CDT, plane", Coverage::Covered)).unwrap();
        for (r, c) in m.per_frame.iter().zip(&cdt.per_frame) {
            assert_eq!(r.hull.inside.valid_pixels + r.hull.outside.valid_pixels, r.valid_pixels);
            assert_eq!(r.hull.inside.valid_pixels, c.valid_pixels);
        }
        assert!(m.hull.inside.mean.is_some() && m.hull.outside.mean.is_some());
    }
    assert!(
        matches!(&report.methods[0].kind, MethodKind::Model { variant: Variant::PLMR, checkpoint, step: None, .. } if checkpoint.ends_with("step-0"))
    );

    // The model row's frame s0/001 is what a direct forward of that checkpoint on the training
    // crate's validation input scores.
    let (_vs, mcfg, model) = structmdc_models::load_checkpoint(&p, tch::Device::Cpu).unwrap();
    let prepared = structmdc_train::data::PreparedData::open(&data).unwrap();
    let frame = prepared.test_frames[1].clone();
    let spec = structmdc_infer::InputSpec { fill_mode: FillMode::Plane, ..structmdc_infer::InputSpec::for_variant(mcfg.variant) };
    let v = structmdc_train::data::load_val_frame(&prepared, &frame, &spec).unwrap();
    let (h, w) = (H as i64, W as i64);
    let pred = tch::no_grad(|| {
        model.forward(
            &tch::Tensor::from_slice(&v.input.image).view([1, 3, h, w]),
            &tch::Tensor::from_slice(&v.input.input_depth).view([1, 1, h, w]),
            &tch::Tensor::from_slice(&v.input.input_validity).view([1, 1, h, w]),
            &tch::Tensor::from_slice(&v.input.k).view([1, 3, 3]),
        )
    });
    let pred = Vec::<f32>::try_from(pred.flatten(0, -1)).unwrap();
    let direct = structmdc_metrics::evaluate_image(&pred, &v.ground_truth.data, None, &report.metrics).unwrap();
    let row = &report.methods[1].per_frame[1];
    assert_eq!(row.frame, "s0/001");
    assert!(rel_close(row.errors.unwrap().mae_mm, direct.errors.unwrap().mae_mm, 1e-9));
    assert!(rel_close(row.errors.unwrap().irmse_per_km, direct.errors.unwrap().irmse_per_km, 1e-9));

    // Both formats, both tables.
    let md_table = render_table(&report, TableFormat::Md);
    let tex = render_table(&report, TableFormat::Latex);
    for n in &names {
        assert!(md_table.contains(n) && tex.contains(&table::latex_escape(n)), "{n}");
    }
    assert!(tex.contains("run\\_plmr"), "{tex}");
    let abl = render_ablation_table(&report, TableFormat::Md).unwrap();
    let rows: Vec<&str> = abl.lines().filter(|l| l.starts_with("| P")).collect();
    assert_eq!(rows.len(), 2, "{abl}");
    assert!(rows[0].starts_with("| P (KBNet) |") && rows[1].starts_with("| P+L+M+R (Struct-MDC) |"), "{abl}");
    let abl_tex = render_ablation_table(&report, TableFormat::Latex).unwrap();
    assert!(abl_tex.find("P (KBNet) &").unwrap() < abl_tex.find("P+L+M+R (Struct-MDC) &").unwrap());
    assert!(out.join("ablation.tex").is_file());

    // Figures: frame 0 (count 1) and s0/002; grid decodes; one point cloud per model whose
    // vertex count is the number of pixels with a valid (finite, positive) prediction: all.
    assert_eq!(report.figures.len(), 2);
    let best = best_model(&report).unwrap().name.clone();
    for (fig, frame) in report.figures.iter().zip(["s0/000", "s0/002"]) {
        assert_eq!(fig.frame, frame);
        assert_eq!(fig.best_method.as_deref(), Some(best.as_str()));
        let grid = image::open(&fig.grid).unwrap();
        assert!(grid.width() > 4 * W && grid.height() > 2 * H, "{}x{}", grid.width(), grid.height());
        assert_eq!(fig.tiles.len(), 4 + 2 + 1 + 2);
        assert!(fig.depth_range[0] > 1.0 && fig.depth_range[1] < 5.0 && fig.depth_range[0] < fig.depth_range[1]);
        assert!(fig.error_range[1] > 0.0);
        assert_eq!(fig.point_clouds.len(), 2);
        for pc in &fig.point_clouds {
            let header = std::fs::read(&pc.path).unwrap();
            let text = String::from_utf8_lossy(&header[..200]);
            let count: usize = text.lines().find_map(|l| l.strip_prefix("element vertex ")).unwrap().trim().parse().unwrap();
            assert_eq!(count, (W * H) as usize);
            assert_eq!(pc.vertices, count);
            let v = read_ply(&pc.path).unwrap();
            assert_eq!(v.len(), count);
            // Vertex 0 is pixel (0, 0): x / z = (0 - cx) / fx.
            let (xyz, _) = v[0];
            assert!(((xyz[0] / xyz[2]) as f64 - (-K.cx / K.fx)).abs() < 1e-5);
        }
    }
    assert!(out.join("figures/s0-002.png").is_file());
}

#[test]
fn bad_input_is_an_error_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let data = prepared(dir.path());
    let missing = dir.path().join("nope");
    let e = run_eval(&EvalConfig { data: data.clone(), checkpoints: vec![missing.clone()], ..EvalConfig::default() }).unwrap_err();
    assert!(e.to_string().contains("nope"), "{e}");
    let e = run_eval(&EvalConfig { data: missing, ..EvalConfig::default() }).unwrap_err();
    assert!(e.to_string().contains("nope"), "{e}");
    let e = run_eval(&EvalConfig { data: data.clone(), classical: false, ..EvalConfig::default() }).unwrap_err();
    assert!(matches!(e, EvalError::Config(_)));
    let e = run_eval(&EvalConfig { data: data.clone(), min_depth: 5.0, max_depth: 1.0, ..EvalConfig::default() }).unwrap_err();
    assert!(matches!(e, EvalError::Config(_)));
    let e = run_eval(&EvalConfig { data: data.clone(), figures: vec![FigureSelect::Count(1)], ..EvalConfig::default() }).unwrap_err();
    assert!(matches!(e, EvalError::Config(_)), "figures without out");
    let e = run_eval(&EvalConfig {
        data: data.clone(),
        out: Some(dir.path().join("o")),
        figures: vec![FigureSelect::Frame("s9/123".into())],
        ..EvalConfig::default()
    })
    .unwrap_err();
    assert!(e.to_string().contains("s9/123"), "{e}");
    // An output folder inside the prepared data is refused before anything is written there.
    let inside = data.join("eval-out");
    let e = run_eval(&EvalConfig { data: data.clone(), out: Some(inside.clone()), ..EvalConfig::default() }).unwrap_err();
    assert!(e.to_string().contains("lies inside the input prepared data"), "{e}");
    assert!(!inside.exists());
    // A truncated ground truth names the file.
    std::fs::write(data.join("s0/ground_truth/001.png"), b"\x89PNG broken").unwrap();
    let e = run_eval(&EvalConfig { data: data.clone(), ..EvalConfig::default() }).unwrap_err();
    assert!(e.to_string().contains("001.png"), "{e}");
    // A run folder without `checkpoints/latest`.
    let run = dir.path().join("run");
    std::fs::create_dir_all(run.join("checkpoints")).unwrap();
    let e = run_eval(&EvalConfig { data: data.clone(), checkpoints: vec![run.clone()], ..EvalConfig::default() }).unwrap_err();
    assert!(e.to_string().contains("latest"), "{e}");
    assert_eq!(checkpoint_label(&run.join("checkpoints/step-7")), "run/step-7");
    assert_eq!(checkpoint_label(Path::new("a/b/model.safetensors")), "b");
    assert!("x/y/z".parse::<FigureSelect>().is_err());
    assert_eq!("s0/1".parse::<FigureSelect>().unwrap(), FigureSelect::Frame("s0/1".into()));
    assert_eq!("latex".parse::<TableFormat>().unwrap(), TableFormat::Latex);
    assert!("html".parse::<TableFormat>().is_err());
    assert_eq!("train".parse::<EvalSplit>().unwrap(), EvalSplit::Train);
}

#[test]
fn the_centre_crop_protocol_scores_only_the_inner_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let data = prepared(dir.path());
    let p = dir.path().join("p");
    tiny_checkpoint(&p, Variant::P, 1);
    let run = |margin: u32| {
        run_eval(&EvalConfig { data: data.clone(), checkpoints: vec![p.clone()], crop_margin: margin, ..EvalConfig::default() }).unwrap()
    };
    let (full, centre) = (run(0), run(4));
    for (a, b) in full.methods.iter().zip(&centre.methods) {
        assert_eq!(a.name, b.name);
        let (na, nb): (u64, u64) = (a.per_frame.iter().map(|f| f.valid_pixels).sum(), b.per_frame.iter().map(|f| f.valid_pixels).sum());
        // A mesh row's covered pixels may all lie inside the crop; every row that scores the whole frame loses the border.
        let whole_frame = !a.name.contains("covered pixels");
        assert!(nb > 0 && nb <= na && (!whole_frame || nb < na), "{}: {nb} scored pixels with the margin, {na} without", a.name);
    }
    // The network ran on the cropped frame (K shifted), so its errors differ, not just its pixel
    // count. `e0 != e4` alone compares two different pixel sets and held either way; so, on s0/001:
    // the centre row is the cropped frame's forward scored on the inner pixels, and that forward
    // differs from the full frame's on those pixels (were eval only dropping the border from the
    // scoring, they would be the same bits).
    let (e0, e4) = (full.methods[0].metrics.mean.as_ref().unwrap().mae_mm, centre.methods[0].metrics.mean.as_ref().unwrap().mae_mm);
    assert!(e0 != e4, "{e0} {e4}");
    let (_vs, mcfg, model) = structmdc_models::load_checkpoint(&p, tch::Device::Cpu).unwrap();
    let prepared = structmdc_train::data::PreparedData::open(&data).unwrap();
    let spec = structmdc_infer::InputSpec { fill_mode: FillMode::Plane, ..structmdc_infer::InputSpec::for_variant(mcfg.variant) };
    let v = structmdc_train::data::load_val_frame(&prepared, &prepared.test_frames[1], &spec).unwrap();
    let inner: Vec<bool> = (0..H).flat_map(|y| (0..W).map(move |x| x >= 4 && y >= 4 && x < W - 4 && y < H - 4)).collect();
    let centre_pred = v.input.predict_centre(4, &model, tch::Device::Cpu).unwrap();
    let full_pred = v.input.predict(&model, tch::Device::Cpu).unwrap();
    let row = &centre.methods[0].per_frame[1];
    assert_eq!(row.frame, "s0/001");
    let mae = structmdc_metrics::evaluate_image(&centre_pred, &v.ground_truth.data, Some(&inner), &centre.metrics).unwrap();
    // The same forward of the same input in this process: the same bits, so the same f64 MAE.
    assert!(rel_close(row.errors.unwrap().mae_mm, mae.errors.unwrap().mae_mm, 1e-9), "{row:?} vs {mae:?}");
    // Per pixel, not through the MAE: this random network's output is nearly flat, so the two MAEs
    // differ by 5e-6 relative only, too close to float32 rounding to compare across CPUs, while the
    // largest change of a pixel (0.012 m of 0.2 m measured) is 1e5 times that rounding (~1e-7 of the
    // value); 1e-3 of the output's scale lies far between the two.
    let inner_pairs = || centre_pred.iter().zip(&full_pred).zip(&inner).filter(|(_, &i)| i).map(|(ab, _)| ab);
    let moved = inner_pairs().map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    let scale = inner_pairs().map(|(_, b)| b.abs()).fold(0.0f32, f32::max);
    assert!(moved > 1e-3 * scale, "cropping moved no prediction: max |change| {moved} m, predictions up to {scale} m");
    // A margin that leaves too little of the frame is an error, not a panic.
    assert!(run_eval(&EvalConfig { data, checkpoints: vec![p], crop_margin: 1000, ..EvalConfig::default() }).is_err());
}

/// `run_checkpoint: best-validation` scores the run's saved step with the lowest validation MAE
/// (here the earlier of two, not `latest`); a run without a validation log is an error naming it.
#[test]
fn a_run_folder_is_scored_at_its_best_validation_step_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let data = prepared(dir.path());
    let run = dir.path().join("run_plm");
    tiny_checkpoint(&run.join("checkpoints/step-200"), Variant::PLM, 3);
    tiny_checkpoint(&run.join("checkpoints/step-400"), Variant::PLM, 4);
    std::fs::write(run.join("checkpoints/latest"), "step-400\n").unwrap();
    let base = EvalConfig { data: data.clone(), checkpoints: vec![run.clone()], classical: false, ..EvalConfig::default() };
    let name = |cfg: &EvalConfig| run_eval(cfg).unwrap().methods[0].name.clone();
    assert_eq!(name(&base), "P+L+M [run_plm/step-400]");

    let best = EvalConfig { run_checkpoint: RunCheckpoint::BestValidation, ..base.clone() };
    let e = run_eval(&best).unwrap_err();
    assert!(e.to_string().contains("val_log.jsonl"), "{e}");
    let record = |step: u64, mae: f64| {
        let mae = format!("{mae}");
        format!(
            r#"{{"step":{step},"frames":3,"frames_without_valid_pixels":0,"metrics":{{"mae_mm":{mae},"rmse_mm":1.0,"imae_per_km":1.0,"irmse_per_km":1.0,"delta_1_05":0.0,"delta_1_10":0.0,"delta_1_25":0.0,"delta_1_25_2":0.0,"delta_1_25_3":0.0}},"seconds":0.1}}"#
        )
    };
    let log = [record(0, 3000.0), record(200, 410.5), record(400, 520.0)].join("\n") + "\n";
    std::fs::write(run.join("val_log.jsonl"), log).unwrap();
    assert_eq!(name(&best), "P+L+M [run_plm/step-200]");
}

#[test]
fn the_cdt_residual_rows_follow_the_model_rows_and_correct_inside_the_hull_only() {
    let dir = tempfile::tempdir().unwrap();
    let data = prepared(dir.path());
    let (p, q) = (dir.path().join("a/model.safetensors"), dir.path().join("b/model.safetensors"));
    tiny_checkpoint(&p, Variant::PLMR, 3);
    tiny_checkpoint(&q, Variant::P, 4);
    let cfg = EvalConfig { data: data.clone(), checkpoints: vec![p.clone(), q.clone()], cdt_residual: true, ..EvalConfig::default() };
    let r = run_eval(&cfg).unwrap();
    let corrected: Vec<bool> = r.methods.iter().map(|m| matches!(m.kind, MethodKind::Model { cdt_residual: true, .. })).collect();
    assert_eq!(corrected[..4], [false, false, true, true], "{:?}", r.methods.iter().map(|m| &m.name).collect::<Vec<_>>());
    for (plain, fixed) in [(&r.methods[0], &r.methods[2]), (&r.methods[1], &r.methods[3])] {
        assert!(fixed.name.contains("+ CDT residual"), "{}", fixed.name);
        // An untrained network is far off; at the features the depth is known, and in between the
        // planes are nearly linear in the image: inside the hull the correction is far better.
        let (pi, fi) = (plain.hull.inside.mean.unwrap().mae_mm, fixed.hull.inside.mean.unwrap().mae_mm);
        assert!(fi < 0.2 * pi, "{}: in the hull {fi} against {pi} mm", fixed.name);
        // Outside it nothing changes.
        assert_eq!(fixed.hull.outside.mean, plain.hull.outside.mean, "{}", fixed.name);
    }
    // The correction needs the whole frame predicted.
    let e = run_eval(&EvalConfig { crop_margin: 4, ..cfg.clone() }).unwrap_err().to_string();
    assert!(e.contains("crop margin"), "{e}");

    // --sequences: the split's frames of the named sequences; a sequence it lacks is an error.
    let only = run_eval(&EvalConfig { data: data.clone(), sequences: vec!["s0".into()], ..EvalConfig::default() }).unwrap();
    assert_eq!(only.frames, ["s0/000", "s0/001", "s0/002"]);
    let e = run_eval(&EvalConfig { data, sequences: vec!["s9".into()], ..EvalConfig::default() }).unwrap_err().to_string();
    assert!(e.contains("s9"), "{e}");
}
