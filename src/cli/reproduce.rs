//! `uvo reproduce`: the paper's three experiments (library: `uvo::reproduce`).

use std::path::PathBuf;
use uvo::reproduce::plan::Scale;
use uvo::reproduce::{reproduce, ReproduceOptions};

#[derive(clap::Args)]
pub struct ReproduceArgs {
    /// A KITTI odometry root (00-07 train/val, 08-10 test, 13 and 15 loop closure); default: a synthetic world.
    #[arg(long)]
    pub kitti: Option<PathBuf>,
    /// quick (lavapipe, two cores, under an hour) or full (a real GPU, paper-sized budgets).
    #[arg(long, default_value = "quick")]
    pub scale: String,
    /// Seeds per loss (mean and spread over them).
    #[arg(long, default_value_t = 3)]
    pub seeds: usize,
    /// Output folder: REPRODUCTION.md, reproduction.json, figures, runs (reused when resumed).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: ReproduceArgs) -> anyhow::Result<()> {
    let inputs: Vec<(&str, &std::path::Path)> = args
        .kitti
        .iter()
        .map(|p| ("--kitti", p.as_path()))
        .collect();
    let _claim = super::outputs::claim(&[super::outputs::folder("--out", &args.out)], &inputs)?;
    let command_line = std::iter::once("uvo".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    let o = ReproduceOptions {
        out: args.out,
        kitti: args.kitti,
        scale: Scale::parse(&args.scale)?,
        seeds: args.seeds,
        command_line,
    };
    let done = reproduce(&o)?;
    println!("report: {}", done.report.display());
    println!("numbers: {}", done.json.display());
    println!("wall time: {:.1} s", done.wall_seconds);
    Ok(())
}
