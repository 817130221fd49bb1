//! `uvo eval`: score odometry against ground truth (KITTI metric, ATE, RPE,
//! uncertainty calibration, plots, Markdown report).

use clap::Args;
use std::path::PathBuf;
use uvo::eval::ate::Alignment;
use uvo::eval::run::{plots_dir, run_eval, text_output, EvalOptions};

#[derive(Args)]
pub struct EvalArgs {
    /// Ground truth: a KITTI pose file, or a folder of NN.txt files.
    #[arg(long)]
    pub gt: PathBuf,
    /// Estimate: a pose file, or a folder with the same NN.txt names.
    #[arg(long)]
    pub est: PathBuf,
    /// Per-step covariances (6 or 21 numbers a line, [rho; phi]): a file, or a
    /// folder of NN_cov.txt (or NN.txt) files for folder inputs.
    #[arg(long)]
    pub cov: Option<PathBuf>,
    /// Print exactly one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Write the figures (PNG and SVG) into this folder.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Write the tables and figures into one Markdown file.
    #[arg(long, value_name = "FILE.md")]
    pub report: Option<PathBuf>,
    /// Alignment of the estimate before the ATE.
    #[arg(long, value_enum, default_value = "none")]
    pub align: Alignment,
    /// Validation pair on which a fixed per-axis interval is fitted, for the
    /// calibration comparison.
    #[arg(long, num_args = 2, value_names = ["VAL_EST", "VAL_GT"])]
    pub fixed_interval_from: Option<Vec<PathBuf>>,
    /// Draw a covariance ellipse every this many frames.
    #[arg(long, default_value_t = 100)]
    pub ellipse_every: usize,
    /// Compound the windows as if the steps' errors were independent, even
    /// where the covariances' manifest records their lag correlations
    /// (`uvo recalibrate --lags`, applied by `uvo infer`).
    #[arg(long)]
    pub independent_windows: bool,
}

pub fn run(a: EvalArgs) -> anyhow::Result<()> {
    let mut inputs = vec![("--gt", a.gt.as_path()), ("--est", a.est.as_path())];
    inputs.extend(a.cov.iter().map(|p| ("--cov", p.as_path())));
    for p in a.fixed_interval_from.iter().flatten() {
        inputs.push(("--fixed-interval-from", p.as_path()));
    }
    let figures_dir = plots_dir(a.plots.as_deref(), a.report.as_deref());
    let mut outputs = Vec::new();
    if let Some(d) = &figures_dir {
        let option = if a.plots.is_some() {
            "--plots"
        } else {
            "--report's figures"
        };
        outputs.push(super::outputs::folder(option, d));
    }
    if let Some(r) = &a.report {
        outputs.push(super::outputs::file("--report", r));
    }
    let _claim = super::outputs::claim(&outputs, &inputs)?;
    let opts = EvalOptions {
        gt: a.gt,
        est: a.est,
        cov: a.cov,
        alignment: a.align,
        fixed_interval_from: a.fixed_interval_from.map(|v| (v[0].clone(), v[1].clone())),
        plots: a.plots,
        report: a.report,
        ellipse_every: a.ellipse_every,
        independent_windows: a.independent_windows,
    };
    let outcome = run_eval(&opts)?;
    if !outcome.plot_text {
        eprintln!("uvo: note: no font found (install fonts-dejavu-core or set UVO_FONT): figures have no text");
    }
    if a.json {
        let figures = uvo::eval::figures_json::figures_json(&outcome.evaluation.figures)?;
        println!("{}", serde_json::to_string(&figures)?);
    } else {
        print!("{}", text_output(&outcome));
        for p in &outcome.written {
            println!("wrote {}", p.display());
        }
    }
    Ok(())
}
