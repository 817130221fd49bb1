//! `uvo loopclose` as a library call: odometry by inference, loop candidates
//! by SeqSLAM, verification of each candidate by the network on the image
//! pair (a 2-frame sequence, fresh LSTM state) and the covariance gate, two
//! pose-graph solutions (fixed and network covariances), the files and the
//! Table III figures.

use super::edges::{build_graph, fixed_covariance, EdgeWeights, LoopEdge};
use super::gate::{odometry_between, GateResult, LoopGate, Verdict};
use super::loop_file::write_loops;
use super::options::{CovarianceMode, LoopCloseOptions};
use super::report::markdown;
use super::revisits::{ground_truth_revisits, score_detector, DetectorScore};
use super::table::{
    score_row, table_markdown, TableRow, FIXED_COVARIANCE, NETWORK_COVARIANCE, NO_LOOPS,
};
use crate::data::cache::FrameStack;
use crate::data::sequences::{check_sequences, open_sequence, sequence_frames};
use crate::eval::kitti_metric::{trajectory_distances, SEGMENT_LENGTHS_M};
use crate::files::write_atomic;
use crate::gpu::Gpu;
use crate::infer::Predictor;
use crate::lie::pose_file::write_poses;
use crate::lie::Pose;
use crate::model::Checkpoint;
use crate::posegraph::loop_detect::{detect, LoopCandidate};
use crate::posegraph::loop_detect_descriptor::describe;
use crate::posegraph::{optimize, SolveReport};
use anyhow::{bail, Context, Result};
use nalgebra::Matrix6;
use std::path::PathBuf;
use std::sync::Arc;

/// One candidate of the place recognition and what the verification made of it.
#[derive(Clone, Debug)]
pub struct CandidateCheck {
    pub candidate: LoopCandidate,
    /// The network's pose and covariance for the pair (matched, query).
    pub edge: LoopEdge,
    pub gate: GateResult,
}

pub struct LoopCloseOutcome {
    /// Exactly 3 (no loops, fixed covariance, network covariance); empty without ground truth.
    pub rows: Vec<TableRow>,
    pub detector: DetectorScore,
    /// The trajectory written as `OUT/NN.txt` (KITTI format).
    pub trajectory: PathBuf,
    /// Table III as a Markdown table (empty without rows).
    pub table_markdown: String,
    pub sequence: String,
    pub frames: usize,
    pub checks: Vec<CandidateCheck>,
    pub gate: LoopGate,
    /// The covariance every edge gets in the fixed-covariance solution.
    pub fixed_covariance: Matrix6<f64>,
    pub fixed_solve: SolveReport,
    pub network_solve: SolveReport,
    /// Why there is no table, when there is none.
    pub table_note: Option<String>,
    /// Every file written, `OUT/NN.txt` first.
    pub files: Vec<PathBuf>,
}

impl LoopCloseOutcome {
    pub fn accepted(&self) -> impl Iterator<Item = &CandidateCheck> {
        self.checks
            .iter()
            .filter(|c| c.gate.verdict == Verdict::Accepted)
    }
    /// Candidates whose pose agrees with the odometry within the gate's
    /// threshold (all the accepted ones when the gate tests it).
    pub fn consistent(&self) -> usize {
        self.checks
            .iter()
            .filter(|c| self.gate.is_consistent(&c.gate))
            .count()
    }
    pub fn count(&self, verdict: Verdict) -> usize {
        self.checks
            .iter()
            .filter(|c| c.gate.verdict == verdict)
            .count()
    }
}

fn pair_frames(frames: &FrameStack, i: usize, j: usize) -> FrameStack {
    let mut rgb = Vec::with_capacity(2 * frames.frame_bytes());
    rgb.extend_from_slice(frames.frame(i));
    rgb.extend_from_slice(frames.frame(j));
    FrameStack {
        width: frames.width,
        height: frames.height,
        frames: 2,
        rgb,
    }
}

fn check_options(opts: &LoopCloseOptions) -> Result<LoopGate> {
    if opts.chunk == 0 {
        bail!("inference chunk must be at least 1 step");
    }
    if !(opts.revisit_radius > 0.0 && opts.revisit_radius.is_finite()) {
        bail!(
            "revisit radius must be a positive number of metres, got {}",
            opts.revisit_radius
        );
    }
    let gate = LoopGate::new(opts.gate_probability, opts.max_loop_translation)?;
    Ok(if opts.odometry_gate {
        gate
    } else {
        gate.without_consistency()
    })
}

pub fn run(gpu: &Arc<Gpu>, opts: &LoopCloseOptions) -> Result<LoopCloseOutcome> {
    let gate = check_options(opts)?;
    check_sequences(
        &opts.data,
        std::slice::from_ref(&opts.sequence),
        "--sequence",
    )?;
    let ck = Checkpoint::load(&opts.checkpoint)
        .with_context(|| format!("--checkpoint {}", opts.checkpoint.display()))?;
    let cfg = ck.params.config.clone();
    let seq = open_sequence(&opts.data, &opts.sequence, &cfg, opts.resize)?;
    let frames = sequence_frames(&seq, &cfg)?;
    let name = &opts.sequence;

    let mut predictor = Predictor::new(gpu, &cfg, opts.chunk, None, 0)?;
    predictor.set_parameters(&ck.params)?;
    if opts.recalibration {
        predictor.set_recalibration(ck.recalibration.clone());
    }
    let prediction = predictor
        .predict(&frames)
        .with_context(|| format!("sequence {name}: odometry"))?;
    let steps = prediction.relative_poses();
    let step_covs = prediction.step_covariances();
    let odometry = prediction.global_poses();

    // Thumbnails one image at a time: full-size KITTI frames would not all fit in memory.
    let mut thumbs = Vec::with_capacity(seq.len());
    for k in 0..seq.len() {
        thumbs.push(describe(&seq.read_rgb(k)?, opts.detector.thumbnail));
    }
    let candidates = detect(&thumbs, &opts.detector);

    let mut pair_predictor = Predictor::new(gpu, &cfg, 1, None, 0)?;
    pair_predictor.set_parameters(&ck.params)?;
    let mut checks = Vec::with_capacity(candidates.len());
    for c in &candidates {
        let (i, j) = (c.matched, c.query);
        let pair = pair_predictor
            .predict(&pair_frames(&frames, i, j))
            .with_context(|| format!("loop pair {i} -> {j}"))?;
        let est = &pair.steps[0];
        let (odo_pose, odo_cov) =
            odometry_between(&steps, &step_covs, i, j, &prediction.lag_correlation);
        let result = gate.check(&est.pose, &est.covariance, &odo_pose, &odo_cov);
        checks.push(CandidateCheck {
            candidate: *c,
            edge: LoopEdge {
                i,
                j,
                pose: est.pose,
                covariance: est.covariance,
            },
            gate: result,
        });
    }
    let accepted: Vec<LoopEdge> = checks
        .iter()
        .filter(|c| c.gate.verdict == Verdict::Accepted)
        .map(|c| c.edge.clone())
        .collect();

    let fixed_cov = fixed_covariance(&step_covs);
    let mut fixed_graph = build_graph(&steps, &step_covs, &accepted, EdgeWeights::Fixed(fixed_cov))
        .context("fixed-covariance graph")?;
    let fixed_solve = optimize(&mut fixed_graph, &opts.solver).context("fixed-covariance solve")?;
    let mut network_graph = build_graph(&steps, &step_covs, &accepted, EdgeWeights::Network)
        .context("network-covariance graph")?;
    let network_solve =
        optimize(&mut network_graph, &opts.solver).context("network-covariance solve")?;

    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("{}: cannot create folder", opts.out.display()))?;
    let trajectory = opts.out.join(format!("{name}.txt"));
    let chosen: &[Pose] = match (opts.no_loops, opts.cov) {
        (true, _) => &odometry,
        (false, CovarianceMode::Network) => &network_graph.poses,
        (false, CovarianceMode::Fixed) => &fixed_graph.poses,
    };
    write_poses(&trajectory, chosen)?;
    let odometry_file = opts.out.join(format!("{name}_odometry.txt"));
    write_poses(&odometry_file, &odometry)?;
    let loops_file = opts.out.join(format!("{name}_loops.txt"));
    let accepted_with_distance: Vec<(LoopEdge, f64)> = checks
        .iter()
        .filter(|c| c.gate.verdict == Verdict::Accepted)
        .map(|c| (c.edge.clone(), c.gate.mahalanobis_sq))
        .collect();
    write_loops(&loops_file, &accepted_with_distance)?;

    let candidate_pairs: Vec<(usize, usize)> =
        checks.iter().map(|c| (c.edge.j, c.edge.i)).collect();
    let accepted_pairs: Vec<(usize, usize)> = accepted.iter().map(|l| (l.j, l.i)).collect();
    let (rows, detector, table_note) = match &seq.poses {
        None => (
            Vec::new(),
            score_detector(&candidate_pairs, &accepted_pairs, None, opts.revisit_radius, opts.revisit_min_gap),
            Some(format!(
                "no ground truth ({} is missing): Table III and the detector's precision / recall need it",
                crate::data::kitti::pose_path(&opts.data, name).display()
            )),
        ),
        Some(gt) => {
            let (listed, source) = ground_truth_revisits(&opts.data, name, gt, opts.revisit_radius, opts.revisit_min_gap)?;
            let detector = score_detector(&candidate_pairs, &accepted_pairs, Some((listed.as_slice(), gt.as_slice(), source)), opts.revisit_radius, opts.revisit_min_gap);
            let path = trajectory_distances(gt).last().copied().unwrap_or(0.0) as f64;
            if path <= SEGMENT_LENGTHS_M[0] {
                let note = format!("the ground truth's path is {path:.1} m, shorter than the KITTI metric's shortest segment ({} m): no Table III", SEGMENT_LENGTHS_M[0]);
                (Vec::new(), detector, Some(note))
            } else {
                let rows = vec![
                    score_row(NO_LOOPS, gt, &odometry)?,
                    score_row(FIXED_COVARIANCE, gt, &fixed_graph.poses)?,
                    score_row(NETWORK_COVARIANCE, gt, &network_graph.poses)?,
                ];
                (rows, detector, None)
            }
        }
    };
    let table = if rows.is_empty() {
        String::new()
    } else {
        table_markdown(&rows)
    };
    let report_file = opts.out.join("loopclose.md");
    let outcome = LoopCloseOutcome {
        rows,
        detector,
        trajectory: trajectory.clone(),
        table_markdown: table,
        sequence: name.clone(),
        frames: frames.frames,
        checks,
        gate,
        fixed_covariance: fixed_cov,
        fixed_solve,
        network_solve,
        table_note,
        files: vec![trajectory, odometry_file, loops_file, report_file.clone()],
    };
    write_atomic(&report_file, markdown(&outcome, opts).as_bytes())?;
    Ok(outcome)
}
