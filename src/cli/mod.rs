//! The `uvo` subcommands, one file each.

pub mod info;
pub mod loss;
pub mod propagate;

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
    /// Propagate relative-pose covariances to global poses (SE(3) compounding).
    Propagate(propagate::PropagateArgs),
    /// Evaluate a training loss and its gradient on the GPU (safetensors in/out).
    Loss(loss::LossArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info(a) => info::run(a),
        Command::Propagate(a) => propagate::run(a),
        Command::Loss(a) => loss::run(a),
    }
}
