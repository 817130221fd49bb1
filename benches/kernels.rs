//! `cargo bench`: the kernel benchmark of `uvo bench` (same library code),
//! printed as a table followed by the JSON report. `cargo bench -- --quick`
//! for a short smoke run.

use uvo::bench::{self, Options};
use uvo::gpu::Gpu;

fn main() -> anyhow::Result<()> {
    // cargo passes `--bench`; anything else that is not ours is ignored so
    // that filters from the command line do not break the run.
    let quick = std::env::args().any(|a| a == "--quick");
    let gpu = Gpu::new()?;
    let report = bench::run(&gpu, Options { quick }, |f| {
        eprintln!("  {:<18} {:>10.3} ms {:>8.2} GFLOP/s  {}", f.name, f.median_ms, f.gflops, f.shape);
    })?;
    print!("{}", report.to_text());
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
