//! Forward latency of KBNet (P) and Struct-MDC (P+L+M+R) at 448x608, batch 1, no_grad, one run.
//! `cargo run --release -p structmdc-models --example bench_models -- [iters] [threads] [device]`
use structmdc_models::{run_bench, BenchArgs};

fn main() -> Result<(), structmdc_models::ModelError> {
    let mut args = BenchArgs::default();
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Some(n) = argv.first().and_then(|s| s.parse().ok()) {
        args.iters = n;
    }
    args.threads = argv.get(1).and_then(|s| s.parse().ok()).or(Some(2));
    if let Some(d) = argv.get(2) {
        args.device = d.clone();
    }
    let report = run_bench(&args)?;
    println!("{}", serde_json::to_string_pretty(&report).expect("serialisable report"));
    Ok(())
}
