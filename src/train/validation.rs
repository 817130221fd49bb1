//! Validation: whole-sequence inference on the validation sequences with the
//! current parameters, scored by the evaluation code's KITTI metric (pooled
//! over every segment of every sequence). Sequences too short for a 100 m
//! segment have no KITTI figure; then the best checkpoint is chosen by the
//! mean one-step translation error instead, and the log says so.
//!
//! Each figure is also given as a ratio to the mean-motion baseline's on the
//! same sequences (every step the training set's mean relative pose), the
//! measure of whether a network has learned odometry at all: a ratio of 1
//! is what predicting the mean step gets.

use super::metrics::MetricsLog;
use super::options::TrainOptions;
use super::run_folder::best_checkpoint_path;
use super::state::TrainState;
use crate::data::cache::FrameStack;
use crate::data::kitti::pose_path;
use crate::data::sequences::{open_sequence, sequence_frames};
use crate::eval::kitti_metric::{mean_error, sequence_errors};
use crate::eval::step_agreement::StepPairs;
use crate::gpu::Gpu;
use crate::infer::baseline::{constant_motion_trajectory, mean_relative_pose};
use crate::infer::Predictor;
use crate::lie::pose_file::read_poses;
use crate::lie::Pose;
use crate::model::{Checkpoint, NetworkConfig, Parameters};
use anyhow::{Context, Result};
use serde::Serialize;
use serde_json::json;
use std::path::Path;
use std::sync::Arc;

/// Steps of validation-sequence inference per network call.
const VALIDATION_CHUNK: usize = 32;

/// The validation sequences of a run, loaded once, with their own
/// inference network and the training sequences' mean step.
pub struct Validator {
    sequences: Vec<ValSequence>,
    predictor: Predictor,
    mean_step: Pose,
    /// Validations up to this step (the mean warm-up's, or `--select-after`)
    /// are logged but never kept as best.
    select_after: u64,
}

impl Validator {
    /// `None` when the run has no `--val` sequences.
    pub fn prepare(
        gpu: &Arc<Gpu>,
        opts: &TrainOptions,
        cfg: &NetworkConfig,
    ) -> Result<Option<Validator>> {
        if opts.val.is_empty() {
            return Ok(None);
        }
        Ok(Some(Validator {
            sequences: load_sequences(&opts.data, &opts.val, cfg, opts.resize, "--val")?,
            predictor: validation_predictor(gpu, cfg)?,
            mean_step: training_mean_step(&opts.data, &opts.train)?,
            select_after: opts.mean_warmup.max(opts.select_after),
        }))
    }

    /// Validates `params` (the network's at `step`, or their average), logs
    /// the result, and keeps them as `best.safetensors` when they score best so far.
    /// `raw`: the network's own weights when `params` are their average,
    /// validated too and logged beside as `validation_raw` (what the average changed).
    #[allow(clippy::too_many_arguments)]
    pub fn keep_if_best(
        &mut self,
        params: Parameters,
        raw: Option<Parameters>,
        step: u64,
        pairs_seen: f64,
        state: &mut TrainState,
        run: &Path,
        log: &mut MetricsLog,
    ) -> Result<ValidationResult> {
        let v = validate(
            &mut self.predictor,
            &params,
            &self.sequences,
            Some(&self.mean_step),
        )?;
        // With a mean warm-up the best is chosen among the validations of the
        // run's own loss: a warm-up checkpoint is a model of another loss.
        let eligible = step > self.select_after;
        let standing = state.best_step.is_some_and(|b| b > self.select_after);
        let better = eligible && (!standing || state.best_score.is_none_or(|b| v.score() < b));
        let names: Vec<&str> = self.sequences.iter().map(|s| s.name.as_str()).collect();
        let mut line = json!({ "step": step, "pairs_seen": pairs_seen, "validation": v, "sequences": names, "best": better });
        if let Some(raw) = raw {
            let vr = validate(
                &mut self.predictor,
                &raw,
                &self.sequences,
                Some(&self.mean_step),
            )?;
            line["validation_raw"] = serde_json::to_value(&vr)?;
        }
        log.write(&line)?;
        if better {
            state.best_score = Some(v.score());
            state.best_step = Some(step);
            Checkpoint::new(params).save(&best_checkpoint_path(run))?;
        }
        Ok(v)
    }
}

/// The validation sequences `names` of `data` with their poses (`flag`
/// names the option they came from in messages).
pub fn load_sequences(
    data: &Path,
    names: &[String],
    cfg: &NetworkConfig,
    resize: bool,
    flag: &str,
) -> Result<Vec<ValSequence>> {
    names
        .iter()
        .map(|name| {
            let seq = open_sequence(data, name, cfg, resize)?;
            let poses = seq
                .poses_required()
                .with_context(|| format!("{flag} {name}"))?
                .to_vec();
            Ok(ValSequence {
                name: name.clone(),
                frames: sequence_frames(&seq, cfg)?,
                poses,
            })
        })
        .collect()
}

/// The inference network validation runs.
pub fn validation_predictor(gpu: &Arc<Gpu>, cfg: &NetworkConfig) -> Result<Predictor> {
    Predictor::new(gpu, cfg, VALIDATION_CHUNK, None, 0)
}

/// The mean relative pose of the training sequences: the mean-motion
/// baseline the validation ratios divide by.
pub fn training_mean_step(data: &Path, train: &[String]) -> Result<Pose> {
    let train_poses: Vec<Vec<Pose>> = train
        .iter()
        .map(|n| read_poses(&pose_path(data, n)))
        .collect::<Result<_>>()?;
    mean_relative_pose(&train_poses)
}

pub struct ValSequence {
    pub name: String,
    pub frames: FrameStack,
    pub poses: Vec<Pose>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ValidationResult {
    pub segments: usize,
    /// KITTI t_rel (%) and r_rel (deg/100 m), None without segments.
    pub t_rel_pct: Option<f64>,
    pub r_deg_per_100m: Option<f64>,
    /// Mean over steps of |t_est - t_gt| of the relative pose (m).
    pub step_translation_error_m: f64,
    /// What `best.safetensors` is chosen by: "t_rel" or "step_translation_error".
    pub criterion: &'static str,
    /// The mean-motion baseline's t_rel / r_rel on the same segments, and the
    /// network's figures over them (None without segments or baseline).
    pub baseline_t_rel_pct: Option<f64>,
    pub baseline_r_deg_per_100m: Option<f64>,
    pub t_ratio: Option<f64>,
    pub r_ratio: Option<f64>,
    /// Per axis of the step tangent `[rho; phi]`, the correlation of the
    /// predicted with the true steps over every validation step: near 0 on
    /// an axis the network has not learned (a network that predicts the mean
    /// forward step whatever the motion has about 0 on `rho_z`), 1 when it
    /// follows the truth. None on an axis where either side does not vary.
    pub step_correlation: [Option<f64>; 6],
    /// Per axis, the least-squares slope of the predicted on the true steps:
    /// 1 when the network moves as far as the truth, under 1 when it shrinks
    /// its steps towards the mean (an under-turning network's yaw, `phi_y`).
    /// None on an axis where the truth does not vary.
    pub step_gain: [Option<f64>; 6],
}

impl ValidationResult {
    /// Lower is better.
    pub fn score(&self) -> f64 {
        self.t_rel_pct.unwrap_or(self.step_translation_error_m)
    }
}

/// `mean_step`: the mean relative pose of the training sequences, for the
/// baseline ratios.
pub fn validate(
    predictor: &mut Predictor,
    params: &Parameters,
    sequences: &[ValSequence],
    mean_step: Option<&Pose>,
) -> Result<ValidationResult> {
    predictor.set_parameters(params)?;
    let mut segments = Vec::new();
    let mut baseline_segments = Vec::new();
    let (mut err_sum, mut err_n) = (0.0, 0usize);
    let mut pairs = StepPairs::default();
    for s in sequences {
        let pred = predictor.predict(&s.frames)?;
        let est = pred.global_poses();
        segments.extend(sequence_errors(&s.poses, &est));
        if let Some(step) = mean_step {
            baseline_segments.extend(sequence_errors(
                &s.poses,
                &constant_motion_trajectory(step, s.poses.len()),
            ));
        }
        for (k, step) in pred.steps.iter().enumerate() {
            let gt = s.poses[k].inverse().compose(&s.poses[k + 1]);
            err_sum += (step.pose.t - gt.t).norm();
            err_n += 1;
            pairs.push(&step.pose, &gt);
        }
    }
    let m = mean_error(&segments);
    let agreement = pairs.agreement();
    let has = m.segments > 0;
    let b = (mean_step.is_some() && has).then(|| mean_error(&baseline_segments));
    let ratio = |x: f64, y: f64| (y > 0.0).then_some(x / y);
    Ok(ValidationResult {
        segments: m.segments,
        t_rel_pct: has.then_some(m.t_rel_pct),
        r_deg_per_100m: has.then_some(m.r_deg_per_100m),
        step_translation_error_m: err_sum / err_n.max(1) as f64,
        criterion: if has {
            "t_rel"
        } else {
            "step_translation_error"
        },
        baseline_t_rel_pct: b.as_ref().map(|b| b.t_rel_pct),
        baseline_r_deg_per_100m: b.as_ref().map(|b| b.r_deg_per_100m),
        t_ratio: b.as_ref().and_then(|b| ratio(m.t_rel_pct, b.t_rel_pct)),
        r_ratio: b
            .as_ref()
            .and_then(|b| ratio(m.r_deg_per_100m, b.r_deg_per_100m)),
        step_correlation: agreement.correlation,
        step_gain: agreement.gain,
    })
}

/// Pearson's correlation (the evaluation's): the step correlation of a validation.
pub use crate::eval::correlation::pearson as correlation;
