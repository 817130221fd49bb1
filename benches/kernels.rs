//! `cargo bench`: the benchmark of `uvo bench` (same library code: every
//! kernel case, then the `tiny` network's training step and inference),
//! printed as a table followed by the JSON report. `cargo bench -- --quick`
//! for a short smoke run.

use uvo::bench::{self, Options, Progress};
use uvo::gpu::Gpu;

fn main() -> anyhow::Result<()> {
    // cargo passes `--bench`; anything else that is not ours is ignored so
    // that filters from the command line do not break the run.
    let quick = std::env::args().any(|a| a == "--quick");
    let gpu = Gpu::new()?;
    let report = bench::run(&gpu, &Options::standard(quick)?, |p| match p {
        Progress::Kernel(f) => eprintln!(
            "  {:<18} {:>10.3} ms {:>8.2} GFLOP/s  {}",
            f.name, f.median_ms, f.gflops, f.shape
        ),
        Progress::StepStart(c) => eprintln!(
            "  timing network {} (batch {} x {} pairs) ...",
            c.preset, c.size.batch, c.size.steps
        ),
        Progress::Step(f) => eprintln!(
            "  {:<18} train {:.2} ms/pair, infer {:.2} ms/pair",
            f.preset, f.train_ms_per_pair, f.infer_ms_per_pair
        ),
        // The standard run streams no network (`uvo bench --stream` does).
        Progress::StreamStart(_) | Progress::Stream(_) => {}
    })?;
    print!("{}", report.to_text());
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
