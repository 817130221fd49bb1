//! `uvo demo`: the main job (library: `uvo::train::demo`).

use std::path::PathBuf;
use uvo::train::demo::{run_demo, DemoOptions};

#[derive(clap::Args)]
pub struct DemoArgs {
    #[arg(long, default_value = "runs/demo")]
    pub out: PathBuf,
    /// Seed of the synthetic world.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// Train the whole model here instead of using the bundled one.
    #[arg(long)]
    pub from_scratch: bool,
    /// Seconds of the short training run that measures this machine's
    /// training speed (with --from-scratch: of the whole training).
    #[arg(long)]
    pub train_seconds: Option<f64>,
    /// The pretrained model.
    #[arg(long, default_value = uvo::train::demo::BUNDLED_MODEL)]
    pub model: PathBuf,
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let _claim = super::outputs::claim(
        &[super::outputs::folder("--out", &args.out)],
        &[("--model", &args.model)],
    )?;
    let mut o = DemoOptions::new(args.out, args.seed);
    o.from_scratch = args.from_scratch;
    if let Some(s) = args.train_seconds {
        o.train_seconds = s;
    } else if args.from_scratch {
        o.train_seconds = 3600.0;
    }
    o.model = args.model;
    let summary = run_demo(&o)?;
    println!("report: {}", summary.report.display());
    Ok(())
}
