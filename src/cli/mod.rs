//! The `uvo` subcommands, one file each.

pub mod info;
pub mod posegraph;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "uvo", version, about = "GPU visual odometry with calibrated uncertainty (UVO)")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Show the GPU adapter, backend, driver, limits and features.
    Info(info::InfoArgs),
    /// Solve an SE(3) pose graph (g2o) with Levenberg-Marquardt on a sparse Cholesky.
    Posegraph(posegraph::PosegraphArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info(a) => info::run(a),
        Command::Posegraph(a) => posegraph::run(a),
    }
}
