//! The `uvo` subcommands, one file each.

pub mod bench;
pub mod info;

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
    /// Time the kernels on the adapter: median ms, GFLOP/s, ratio to its FMA ceiling.
    Bench(bench::BenchArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info(a) => info::run(a),
        Command::Bench(a) => bench::run(a),
    }
}
