//! Forward latency of KBNet (P) and Struct-MDC (P+L+M+R) at 448x608, batch 1, no_grad, one run.
//! `cargo run --release --example bench_models -- [iters] [threads] [device] [--reference] [--stages]`
//! (`--reference` times `forward_reference` too, interleaved; `--stages` splits both by module).
use structmdc_models::{run_bench, BenchArgs};

fn main() -> Result<(), structmdc_models::ModelError> {
    let mut args = BenchArgs::default();
    let all: Vec<String> = std::env::args().skip(1).collect();
    args.reference = all.iter().any(|a| a == "--reference");
    args.stages = all.iter().any(|a| a == "--stages");
    let argv: Vec<&String> = all.iter().filter(|a| !a.starts_with("--")).collect();
    if let Some(n) = argv.first().and_then(|s| s.parse().ok()) {
        args.iters = n;
    }
    args.threads = argv.get(1).and_then(|s| s.parse().ok()).or(Some(2));
    if let Some(d) = argv.get(2) {
        args.device = d.to_string();
    }
    let report = run_bench(&args)?;
    for e in &report.entries {
        if let (Some(r), Some(q)) = (e.reference_median_ms, e.fast_over_reference) {
            eprintln!("{}: reference {r:.1} ms, fast {:.1} ms, fast / reference {q:.3}", e.variant.name(), e.median_ms);
        }
        for (stage, r, f) in &e.stages {
            eprintln!("  {stage}: reference {r:.1} ms, fast {f:.1} ms ({:.3})", f / r);
        }
    }
    println!("{}", serde_json::to_string_pretty(&report).expect("serialisable report"));
    Ok(())
}
