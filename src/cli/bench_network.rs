use uvo::gpu::Gpu;
use uvo::model::{timing, NetworkConfig};

#[derive(clap::Args)]
pub struct BenchNetworkArgs {
    /// A preset (paper, tiny, micro) or a network config TOML file.
    #[arg(long, default_value = "tiny")]
    pub preset: String,
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Frame pairs per sequence.
    #[arg(long, default_value_t = 4)]
    pub steps: usize,
    #[arg(long, default_value_t = 3)]
    pub reps: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: BenchNetworkArgs) -> anyhow::Result<()> {
    let cfg = NetworkConfig::from_preset_or_file(&args.preset)?;
    let gpu = Gpu::new()?;
    let t = timing::time_network(&gpu, &cfg, args.batch, args.steps, args.reps)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&t)?);
    } else {
        println!(
            "{} on {}: batch {} x {} pairs, {} parameters: forward {:.2} ms/pair, training step {:.2} ms/pair (median of {})",
            args.preset, t.adapter, t.batch, t.steps, t.parameters, t.forward_ms_per_pair, t.train_step_ms_per_pair, t.reps
        );
    }
    Ok(())
}
