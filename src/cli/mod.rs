//! The `uvo` subcommands, one file each.

pub mod info;
pub mod synth;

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
    /// Render a synthetic driving world in the KITTI odometry layout.
    Synth(synth::SynthArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info(a) => info::run(a),
        Command::Synth(a) => synth::run(a),
    }
}
