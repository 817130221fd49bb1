//! `uvo loopclose`: the loop-closure experiment on one sequence (library: `uvo::loopclose`).

use std::path::PathBuf;
use uvo::gpu::Gpu;
use uvo::loopclose::report::text_summary;
use uvo::loopclose::{run as run_loopclose, CovarianceMode, LoopCloseOptions};

#[derive(clap::Args)]
pub struct LoopcloseArgs {
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// KITTI-layout root (sequences/NN/..., poses/NN.txt for the table).
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long)]
    pub sequence: String,
    /// Output folder: NN.txt, NN_odometry.txt, NN_loops.txt, loopclose.md.
    #[arg(long)]
    pub out: PathBuf,
    /// Which solution NN.txt gets.
    #[arg(long, value_enum, default_value_t = CovarianceMode::Network)]
    pub cov: CovarianceMode,
    /// Write the odometry as NN.txt (the table still shows all three solutions).
    #[arg(long)]
    pub no_loops: bool,
    /// Chi-square(6) probability of the consistency gate.
    #[arg(long, default_value_t = 0.99)]
    pub gate: f64,
    /// Accept every loop candidate within --max-loop-translation, however far
    /// its pose lies from the odometry (the paper's protocol); the distance is
    /// still reported.
    #[arg(long)]
    pub no_odometry_gate: bool,
    /// Longest translation of an accepted loop pose (m).
    #[arg(long, default_value_t = uvo::data::synth::LOOP_RADIUS)]
    pub max_loop_translation: f64,
    /// Frames a loop candidate is at least older than its query (detector's temporal exclusion).
    #[arg(long, default_value_t = uvo::data::synth::LOOP_MIN_GAP)]
    pub exclusion: usize,
    /// Ground-truth revisits (without loops.txt): within this distance (m) ...
    #[arg(long, default_value_t = uvo::data::synth::LOOP_RADIUS)]
    pub revisit_radius: f64,
    /// ... and at least this many frames apart.
    #[arg(long, default_value_t = uvo::data::synth::LOOP_MIN_GAP)]
    pub revisit_gap: usize,
    /// Most Levenberg-Marquardt iterations of each solve.
    #[arg(long, default_value_t = uvo::loopclose::options::DEFAULT_ITERATIONS)]
    pub iters: usize,
    /// Scale images of another size to the network's input size.
    #[arg(long)]
    pub resize: bool,
    /// The network's own covariances, without the checkpoint's recalibration (`uvo recalibrate`).
    #[arg(long)]
    pub no_recalibration: bool,
}

pub fn run(args: LoopcloseArgs) -> anyhow::Result<()> {
    let _claim = super::outputs::claim(
        &[super::outputs::folder("--out", &args.out)],
        &[("--checkpoint", &args.checkpoint), ("--data", &args.data)],
    )?;
    let mut opts = LoopCloseOptions::new(args.checkpoint, args.data, args.sequence, args.out);
    opts.cov = args.cov;
    opts.no_loops = args.no_loops;
    opts.gate_probability = args.gate;
    opts.odometry_gate = !args.no_odometry_gate;
    opts.max_loop_translation = args.max_loop_translation;
    opts.detector.exclusion = args.exclusion;
    opts.revisit_radius = args.revisit_radius;
    opts.revisit_min_gap = args.revisit_gap;
    opts.resize = args.resize;
    opts.recalibration = !args.no_recalibration;
    opts.solver.max_iterations = args.iters;
    let gpu = Gpu::new()?;
    let outcome = run_loopclose(&gpu, &opts)?;
    print!("{}", text_summary(&outcome, &opts));
    Ok(())
}
