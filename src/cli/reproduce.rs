//! `uvo reproduce`: the paper's three experiments (library: `uvo::reproduce`).

use std::path::PathBuf;
use uvo::reproduce::plan::{Evaluated, Scale};
use uvo::reproduce::{reproduce, ReproduceOptions, ReproduceOutcome};

#[derive(clap::Args)]
pub struct ReproduceArgs {
    /// A KITTI odometry root (00-07 train/val, 08-10 test, 13 and 15 loop closure); default: a synthetic world.
    #[arg(long)]
    pub kitti: Option<PathBuf>,
    /// quick (lavapipe, two cores, under an hour: nothing learns), small (the
    /// project's world and the recipe chosen in docs/LEARNING.md: about 100
    /// thousand frame pairs per run, hours on lavapipe) or full (a real GPU,
    /// paper-sized budgets).
    #[arg(long, default_value = "quick")]
    pub scale: String,
    /// Seeds per loss (mean and spread over them).
    #[arg(long, default_value_t = 3)]
    pub seeds: usize,
    /// The flow-pretrained encoder of --scale small (default: runs/flow-small/encoder.safetensors).
    #[arg(long)]
    pub init_encoder: Option<PathBuf>,
    /// Where the training runs live (default OUT/runs); elsewhere, OUT/runs
    /// keeps only each run's config.json and metrics.jsonl and the uvo runs'
    /// chosen parameters, small enough to commit.
    #[arg(long)]
    pub runs: Option<PathBuf>,
    /// Which parameters of each run the tables score: best (the best
    /// validation t_rel, after the scale's --select-after) or average (the
    /// weight average at the last step, no selection). Default: the scale's
    /// (small: average; the others: best).
    #[arg(long)]
    pub evaluate: Option<String>,
    /// Train nothing: record the finished runs (config, metrics and
    /// predictions, kept in OUT), list the others, and write the tables only
    /// once every run has finished (runs trained elsewhere, e.g. by
    /// tools/reproduce-small-lanes.sh). A run recorded in OUT/runs whose
    /// --runs folder is gone (a fresh clone) is reused from its record.
    #[arg(long)]
    pub no_training: bool,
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
        encoder: args.init_encoder,
        runs: args.runs,
        scale: Scale::parse(&args.scale)?,
        seeds: args.seeds,
        evaluate: args.evaluate.as_deref().map(Evaluated::parse).transpose()?,
        no_training: args.no_training,
        command_line,
    };
    match reproduce(&o)? {
        ReproduceOutcome::Written {
            report,
            json,
            wall_seconds,
        } => {
            println!("report: {}", report.display());
            println!("numbers: {}", json.display());
            println!("wall time: {wall_seconds:.1} s");
        }
        ReproduceOutcome::Unfinished {
            recorded,
            not_finished,
            wall_seconds,
        } => {
            println!(
                "recorded (config, metrics, predictions): {}",
                recorded.join(", ")
            );
            println!(
                "not finished: {}; no tables until every run has finished",
                not_finished.join(", ")
            );
            println!("wall time: {wall_seconds:.1} s");
        }
    }
    Ok(())
}
