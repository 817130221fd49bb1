use uvo::bench::{self, Options};
use uvo::gpu::Gpu;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// A short smoke run: fewer, smaller shapes and replays.
    #[arg(long)]
    pub quick: bool,
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let gpu = Gpu::new()?;
    let json = args.json;
    let report = bench::run(&gpu, Options { quick: args.quick }, |f| {
        if !json {
            eprintln!("  {} {:.3} ms {:.2} GFLOP/s  {}", f.name, f.median_ms, f.gflops, f.shape);
        }
    })?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.to_text());
    }
    Ok(())
}
