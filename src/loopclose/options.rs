//! What `uvo loopclose` is asked to do, with the defaults of its detector,
//! gate and solver.

use crate::data::synth::{LOOP_MIN_GAP, LOOP_RADIUS};
use crate::posegraph::loop_detect::LoopDetectorOptions;
use crate::posegraph::SolverOptions;
use std::path::PathBuf;

/// Which solved trajectory `OUT/NN.txt` gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CovarianceMode {
    /// Every edge weighted by the network's own covariance.
    Network,
    /// Every edge weighted by one constant covariance (the "uncertainty-less" case).
    Fixed,
}

impl CovarianceMode {
    pub fn name(self) -> &'static str {
        match self {
            CovarianceMode::Network => "network",
            CovarianceMode::Fixed => "fixed",
        }
    }
}

/// Most Levenberg-Marquardt iterations of each solve. Graphs of consistent
/// odometry converge in tens; an untrained network's (the same tight turn
/// every step, loop edges pulling the circles apart) took up to 2600 on a
/// 900-frame sequence, about 12 s.
pub const DEFAULT_ITERATIONS: usize = 5000;

#[derive(Clone, Debug)]
pub struct LoopCloseOptions {
    pub checkpoint: PathBuf,
    /// KITTI-layout root (`sequences/NN/...`, `poses/NN.txt` if any).
    pub data: PathBuf,
    /// Sequence name, e.g. "00".
    pub sequence: String,
    /// Output folder, created if missing.
    pub out: PathBuf,
    pub cov: CovarianceMode,
    /// Write the odometry as `OUT/NN.txt` (the table still shows all three solutions).
    pub no_loops: bool,
    pub detector: LoopDetectorOptions,
    /// Probability of the chi-square(6) quantile a loop's Mahalanobis
    /// distance (squared) must stay below.
    pub gate_probability: f64,
    /// Reject a loop whose pose disagrees with the odometry beyond that
    /// quantile; without it every candidate within the largest translation
    /// becomes an edge, as the paper adds its detector's loops.
    pub odometry_gate: bool,
    /// Longest translation (m) of an accepted loop pose: a revisit is close.
    pub max_loop_translation: f64,
    pub solver: SolverOptions,
    /// Ground-truth revisits when the data has no `loops.txt`: frames within
    /// this horizontal distance (m) ...
    pub revisit_radius: f64,
    /// ... and at least this many frames apart.
    pub revisit_min_gap: usize,
    /// Steps per network call of the odometry inference.
    pub chunk: usize,
    /// Scale images of another size to the network's input size.
    pub resize: bool,
    /// Apply the checkpoint's recalibration of the covariances (`uvo recalibrate`).
    pub recalibration: bool,
}

impl LoopCloseOptions {
    pub fn new(
        checkpoint: impl Into<PathBuf>,
        data: impl Into<PathBuf>,
        sequence: impl Into<String>,
        out: impl Into<PathBuf>,
    ) -> Self {
        LoopCloseOptions {
            checkpoint: checkpoint.into(),
            data: data.into(),
            sequence: sequence.into(),
            out: out.into(),
            cov: CovarianceMode::Network,
            no_loops: false,
            detector: LoopDetectorOptions {
                exclusion: LOOP_MIN_GAP,
                ..LoopDetectorOptions::default()
            },
            gate_probability: 0.99,
            odometry_gate: true,
            max_loop_translation: LOOP_RADIUS,
            solver: SolverOptions {
                max_iterations: DEFAULT_ITERATIONS,
                ..SolverOptions::default()
            },
            revisit_radius: LOOP_RADIUS,
            revisit_min_gap: LOOP_MIN_GAP,
            chunk: 32,
            resize: false,
            recalibration: true,
        }
    }
}
