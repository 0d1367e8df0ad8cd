//! Parity with the authors' PyTorch code: their checkpoints (both torch formats) imported, run on
//! their inputs, give their outputs (`fixtures/official-small`, made with their classes).

mod common;

use structmdc_models::{import_depth, AuthorsModel, ImportOptions, IntrinsicsScaling, Variant};
use tch::{Device, Tensor};

fn small_kbnet_options() -> ImportOptions {
    ImportOptions { min_pool_sizes: vec![3, 5], max_pool_sizes: vec![3, 7, 9], ..ImportOptions::for_dataset("void").unwrap() }
}

fn reference(name: &str) -> Tensor {
    let (shape, data) = common::read_npy_f32(&common::official(name));
    Tensor::from_slice(&data).view(shape.as_slice())
}

#[test]
fn struct_mdc_forward_and_mdr_equal_the_authors_in_both_formats() {
    common::init();
    let f = common::official_frame();
    let want_depth = reference("structmdc_output_depth.npy");
    let want_mdr = reference("structmdc_mdr_features.npy");
    for file in ["structmdc_depth_model.pth", "structmdc_depth_model-legacy.pth"] {
        let imported =
            import_depth(&common::official(file), AuthorsModel::StructMdc, &ImportOptions::for_dataset("void").unwrap(), Device::Cpu)
                .unwrap_or_else(|e| panic!("{file}: {e}"));
        let r = &imported.report;
        assert_eq!(r.variant, Variant::PLMR);
        assert_eq!(r.config.encoder_image_filters, vec![8, 8, 16, 16, 16]);
        assert_eq!(r.config.encoder_depth_filters, vec![4, 4, 8, 8, 8]);
        assert_eq!(r.config.decoder_filters, vec![16, 8, 8, 8, 4]);
        assert_eq!(r.config.front_end_channels, 8);
        assert_eq!(r.config.intrinsics_scaling, IntrinsicsScaling::HalfResolution);
        // The authors' count (manifest: 207,840) includes their unused level-3 image convolution.
        assert_eq!(r.parameters_authors, 207_840, "{file}");
        assert_eq!(r.parameters_ours + r.skipped.iter().map(|s| s.parameters).sum::<i64>(), 207_840);
        assert_eq!(r.skipped.len(), 1);
        assert_eq!(r.train_step, Some(1));
        assert!(r.ignored_entries.contains(&"optimizer_state_dict".to_string()));

        let (depth, mdr) = tch::no_grad(|| {
            let m = &imported.model;
            (m.forward(&f.image, &f.mesh_depth, &f.validity, &f.k), m.front_end(&f.image, &f.mesh_depth, &f.validity))
        });
        let d_depth = common::max_abs_diff(&depth.view([64, 96]), &want_depth);
        let d_mdr = common::max_abs_diff(&mdr.view([8, 64, 96]), &want_mdr);
        eprintln!("{file}: Struct-MDC depth max |diff| {d_depth:.3e} m, MDR {d_mdr:.3e}");
        assert!(d_depth <= 1e-4, "{file}: depth differs by {d_depth} m");
        assert!(d_mdr <= 1e-4, "{file}: MDR differs by {d_mdr}");
    }
}

#[test]
fn kbnet_forward_equals_the_authors_in_both_formats() {
    common::init();
    let f = common::official_frame();
    let want = reference("kbnet_output_depth.npy");
    for file in ["kbnet_depth_model.pth", "kbnet_depth_model-legacy.pth"] {
        let imported = import_depth(&common::official(file), AuthorsModel::Kbnet, &small_kbnet_options(), Device::Cpu)
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        let r = &imported.report;
        assert_eq!(r.variant, Variant::P);
        assert_eq!((r.config.n_pool_convs, r.config.front_end_channels), (3, 8));
        assert_eq!(r.parameters_authors, 28_976, "{file}");
        let depth = tch::no_grad(|| imported.model.forward(&f.image, &f.sparse_depth, &f.validity, &f.k));
        let d = common::max_abs_diff(&depth.view([64, 96]), &want);
        eprintln!("{file}: KBNet depth max |diff| {d:.3e} m");
        assert!(d <= 1e-4, "{file}: depth differs by {d} m");
    }
}

#[test]
fn per_level_intrinsics_differ_from_the_authors() {
    // The check can fail: with the paper's per-level scaling the same weights give another output.
    common::init();
    let f = common::official_frame();
    let want = reference("kbnet_output_depth.npy");
    let imported =
        import_depth(&common::official("kbnet_depth_model.pth"), AuthorsModel::Kbnet, &small_kbnet_options(), Device::Cpu).unwrap();
    let mut cfg = imported.config.clone();
    cfg.intrinsics_scaling = IntrinsicsScaling::PerLevel;
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let model = structmdc_models::DepthCompletionModel::new(&vs.root(), &cfg);
    let mut vs = vs;
    vs.copy(&imported.vs).unwrap();
    let depth = tch::no_grad(|| model.forward(&f.image, &f.sparse_depth, &f.validity, &f.k));
    let d = common::max_abs_diff(&depth.view([64, 96]), &want);
    assert!(d > 1e-3, "per-level scaling should differ from the authors' output, max |diff| {d}");
}

#[test]
fn wrong_source_and_wrong_pool_count_are_refused() {
    common::init();
    let e = import_depth(&common::official("structmdc_depth_model.pth"), AuthorsModel::Kbnet, &small_kbnet_options(), Device::Cpu)
        .err()
        .expect("a Struct-MDC file as --from kbnet");
    assert!(e.to_string().contains("use --from struct-mdc"), "{e}");
    let e = import_depth(&common::official("kbnet_depth_model.pth"), AuthorsModel::StructMdc, &small_kbnet_options(), Device::Cpu)
        .err()
        .expect("a KBNet file as --from struct-mdc");
    assert!(e.to_string().contains("use --from kbnet"), "{e}");
    // Pool sizes have no weights; only their number (the first 1x1 convolution's input) is checked.
    let four = ImportOptions { min_pool_sizes: vec![3], ..small_kbnet_options() };
    let e =
        import_depth(&common::official("kbnet_depth_model.pth"), AuthorsModel::Kbnet, &four, Device::Cpu).err().expect("4 kernels for 5");
    assert!(e.to_string().contains("the pool pyramid has 5 kernels"), "{e}");
}

#[test]
fn authors_parameter_counts_at_paper_size() {
    // The numbers the authors' code prints for its VOID configuration (their unused weights included).
    use structmdc_models::{parameter_counts, ModelConfig, PoseNetConfig};
    let kbnet = parameter_counts(&ModelConfig::for_variant(Variant::P), &PoseNetConfig::default()).unwrap();
    let smdc = parameter_counts(&ModelConfig::for_variant(Variant::PLMR), &PoseNetConfig::default()).unwrap();
    assert_eq!(kbnet.depth_network_authors, 6_957_764);
    assert_eq!(smdc.depth_network_authors, 7_136_628);
    assert_eq!(smdc.pose_net_authors, 4_063_104);
    assert!(kbnet.depth_network < kbnet.depth_network_authors && smdc.pose_net < smdc.pose_net_authors);
}
