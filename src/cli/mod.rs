//! The `uvo` subcommands, one file each.

pub mod info;
pub mod init;
pub mod forward;
pub mod bench_network;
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
    /// Write a freshly initialised network checkpoint (safetensors, PyTorch names).
    Init(init::InitArgs),
    /// Run a checkpoint on images from a safetensors file (interop checks), optionally with gradients.
    Forward(forward::ForwardArgs),
    /// Time the network's forward and training step per frame pair.
    BenchNetwork(bench_network::BenchNetworkArgs),
    /// Propagate relative-pose covariances to global poses (SE(3) compounding).
    Propagate(propagate::PropagateArgs),
    /// Evaluate a training loss and its gradient on the GPU (safetensors in/out).
    Loss(loss::LossArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info(a) => info::run(a),
        Command::Init(a) => init::run(a),
        Command::Forward(a) => forward::run(a),
        Command::BenchNetwork(a) => bench_network::run(a),
        Command::Propagate(a) => propagate::run(a),
        Command::Loss(a) => loss::run(a),
    }
}
