//! The `uvo` subcommands, one file each.

pub mod bench;
pub mod curve;
pub mod demo;
pub mod eval;
pub mod exit;
pub mod forward;
pub mod infer;
pub mod info;
pub mod init;
pub mod loopclose;
pub mod loss;
pub mod odometry;
pub mod outputs;
pub mod posegraph;
pub mod pretrain_flow;
pub mod propagate;
pub mod recalibrate;
pub mod refresh_bn;
pub mod reproduce;
pub mod synth;
pub mod train;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "uvo",
    version,
    about = "GPU visual odometry with calibrated uncertainty (UVO)"
)]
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
    /// Propagate relative-pose covariances to global poses (SE(3) compounding).
    Propagate(propagate::PropagateArgs),
    /// Score odometry against ground truth: KITTI metric, ATE, RPE, calibration, plots, report.
    Eval(eval::EvalArgs),
    /// Solve an SE(3) pose graph (g2o) with Levenberg-Marquardt on a sparse Cholesky.
    Posegraph(posegraph::PosegraphArgs),
    /// Loop closure with the network's covariances on one sequence: Table III (no loops / fixed / network covariance).
    Loopclose(loopclose::LoopcloseArgs),
    /// Render a synthetic driving world in the KITTI odometry layout.
    Synth(synth::SynthArgs),
    /// Time the kernels (median ms, GFLOP/s, ratio to the FMA ceiling) and the networks' training step and inference per frame pair.
    Bench(bench::BenchArgs),
    /// Run a checkpoint on images from a safetensors file (interop checks), optionally with gradients.
    Forward(forward::ForwardArgs),
    /// Evaluate a training loss and its gradient on the GPU (safetensors in/out).
    Loss(loss::LossArgs),
    /// Train the network on a KITTI-format dataset (checkpoints, metrics, resume).
    Train(uvo::train::TrainOptions),
    /// Pretrain the encoder on ground-truth optical flow (FlowNetS decoder, multi-scale EPE) for `uvo train --init-encoder`.
    PretrainFlow(pretrain_flow::PretrainFlowArgs),
    /// Poses and covariances of whole sequences from a checkpoint.
    Infer(infer::InferArgs),
    /// Fit a per-axis scale of a model's covariances on held-out sequences; every reader applies it.
    Recalibrate(recalibrate::RecalibrateArgs),
    /// Estimate a model's batch-norm running statistics again for its own weights (after weight averaging).
    RefreshBn(refresh_bn::RefreshBnArgs),
    /// A folder of frames from any camera, one at a time, into ROS-ready files (KITTI, TUM, ov_eval, MCAP).
    Odometry(odometry::OdometryArgs),
    /// The main job: fresh synthetic world, bundled model vs mean-motion baseline, short training, report.
    Demo(demo::DemoArgs),
    /// The paper's three experiments (Tables I-III and the weighting figure) in one report.
    Reproduce(reproduce::ReproduceArgs),
    /// Learning curves of training runs: held-out t_rel / r_rel over the baseline's against frame pairs seen.
    Curve(curve::CurveArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info(a) => info::run(a),
        Command::Init(a) => init::run(a),
        Command::Propagate(a) => propagate::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Posegraph(a) => posegraph::run(a),
        Command::Loopclose(a) => loopclose::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Forward(a) => forward::run(a),
        Command::Loss(a) => loss::run(a),
        Command::Train(a) => train::run(a),
        Command::PretrainFlow(a) => pretrain_flow::run(a),
        Command::Infer(a) => infer::run(a),
        Command::Recalibrate(a) => recalibrate::run(a),
        Command::RefreshBn(a) => refresh_bn::run(a),
        Command::Odometry(a) => odometry::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Reproduce(a) => reproduce::run(a),
        Command::Curve(a) => curve::run(a),
    }
}
