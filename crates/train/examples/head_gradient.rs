//! The gradient that reaches a named variable of the depth network, step by step: its size
//! against Adam's epsilon, and whether its direction holds from one step to the next.
//!
//! `cargo run --release -p structmdc-train --example head_gradient -- CONFIG VARIANT STEPS [NAME]`
//!
//! CONFIG is a training configuration (its `data` prepared), NAME a substring of the variable's
//! name (default `output_residual`, the mesh-residual head's convolution). Prints, every step,
//! the largest |gradient|, its RMS, the cosine with the previous step's gradient, and the
//! variable's largest |value| after the step. Asked by the residual heads that did not learn
//! (docs/results/ablation-synth-small.md, round 2).

use std::time::Instant;

use structmdc_train::loader::build_batch;
use structmdc_train::{TrainConfig, Trainer};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: head_gradient CONFIG VARIANT STEPS [NAME]");
        std::process::exit(2);
    }
    let mut cfg = TrainConfig::from_file(&args[1]).expect("config");
    cfg.variant = args[2].parse().expect("variant");
    cfg.progress = false;
    let steps: u64 = args[3].parse().expect("steps");
    let name = args.get(4).map(String::as_str).unwrap_or("output_residual");
    let mut trainer = Trainer::new(&cfg).expect("trainer");
    let spec = trainer.loader_spec();
    let var = trainer
        .model_vs
        .variables()
        .into_iter()
        .find(|(n, _)| n.contains(name))
        .unwrap_or_else(|| panic!("no variable named like {name:?}"))
        .1;
    println!("step,max_abs_grad,rms_grad,cosine_with_previous,max_abs_value,loss");
    let mut previous: Option<tch::Tensor> = None;
    for i in 0..steps {
        let record = trainer.train_step(&build_batch(&spec, i).expect("batch"), Instant::now()).expect("step");
        let g = var.grad().detach().to_kind(tch::Kind::Double).flatten(0, -1);
        let cosine = previous.as_ref().map(|p| {
            let denom = p.norm().double_value(&[]) * g.norm().double_value(&[]);
            if denom > 0.0 {
                p.dot(&g).double_value(&[]) / denom
            } else {
                0.0
            }
        });
        println!(
            "{},{:e},{:e},{},{:e},{:.5}",
            i + 1,
            g.abs().max().double_value(&[]),
            g.square().mean(tch::Kind::Double).sqrt().double_value(&[]),
            cosine.map(|c| format!("{c:.3}")).unwrap_or_default(),
            var.abs().max().double_value(&[]),
            record.loss
        );
        previous = Some(g);
    }
}
