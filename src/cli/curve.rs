//! `uvo curve`: the learning curve of training runs (library: `uvo::train::learning_curve`).

use std::path::PathBuf;
use uvo::train::learning_curve::{parse_run, write_curve};

#[derive(clap::Args)]
pub struct CurveArgs {
    /// A run: LABEL=DIR, or LABEL=DIR+PAIRS with PAIRS frame pairs seen before it
    /// (flow pretraining). Repeat for several runs.
    #[arg(long = "run", required = true)]
    pub runs: Vec<String>,
    /// Folder for STEM.png, STEM.svg and STEM.md.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value = "learning-curve")]
    pub stem: String,
}

pub fn run(args: CurveArgs) -> anyhow::Result<()> {
    let _claim = super::outputs::claim(&[super::outputs::folder("--out", &args.out)], &[])?;
    let runs = args
        .runs
        .iter()
        .map(|s| parse_run(s))
        .collect::<anyhow::Result<Vec<_>>>()?;
    for path in write_curve(&runs, &args.out, &args.stem)? {
        println!("{}", path.display());
    }
    Ok(())
}
