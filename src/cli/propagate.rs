//! `uvo propagate`: global-pose covariances from relative-pose covariances
//! by SE(3) compounding along the trajectory.

use anyhow::{bail, Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use uvo::files::write_atomic;
use uvo::lie::compound::{first_overflow, propagate, Order};
use uvo::lie::covariance_file::{format_covariances, parse_covariances};
use uvo::lie::pose_file::read_poses;

#[derive(Args, Debug)]
pub struct PropagateArgs {
    /// N global poses, KITTI format (12 numbers a line, 3x4 [R|t] row-major).
    #[arg(long)]
    pub poses: PathBuf,
    /// N-1 lines: covariance of T_i = P_{i-1}^-1 P_i (left perturbation,
    /// [rho; phi]); 6 numbers (diagonal) or 21 (upper triangle, row-major).
    #[arg(long)]
    pub cov: PathBuf,
    /// Compounding order: 2 or 4.
    #[arg(long, default_value_t = 4)]
    pub order: u32,
    /// Output file (N lines of 21 numbers); stdout when absent.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: PropagateArgs) -> Result<()> {
    let Some(order) = Order::from_number(args.order) else {
        bail!("--order must be 2 or 4, not {}", args.order);
    };
    let outputs: Vec<_> = args
        .out
        .iter()
        .map(|p| super::outputs::file("--out", p))
        .collect();
    let _claim =
        super::outputs::claim(&outputs, &[("--poses", &args.poses), ("--cov", &args.cov)])?;
    let poses = read_poses(&args.poses)?;
    let text = std::fs::read_to_string(&args.cov)
        .with_context(|| format!("{}: cannot read covariance file", args.cov.display()))?;
    let covs = parse_covariances(&text, &args.cov, poses.len() - 1)?;
    let global = propagate(&poses, &covs, order);
    // Variances near f64's range (1e300) overflow in the compounding: refuse rather than write NaN.
    if let Some(k) = first_overflow(&global) {
        bail!(
            "{}: the compounded covariance overflows f64 at frame {k} (after step {k}, line {k} of the file): its variances are too large to propagate",
            args.cov.display()
        );
    }
    let out = format_covariances(&global);
    match &args.out {
        Some(path) => write_atomic(path, out.as_bytes()),
        None => std::io::stdout()
            .lock()
            .write_all(out.as_bytes())
            .context("cannot write to stdout"),
    }
}
