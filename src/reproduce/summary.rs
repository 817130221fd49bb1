//! `DIR/summary.json`: one record per training run with what a reviewer
//! checks first: its budget and revision, where its test predictions and
//! checkpoint are, its pooled test figures beside the mean-motion
//! baseline's, how well its steps follow the truth on the forward, lateral
//! and yaw axes (correlation and gain; test and, at the chosen checkpoint,
//! validation), and whether it learned (held out at most [`LEARNED_RATIO`]
//! times the baseline on both t_rel and r_rel). Paths are as the command was given `--out`, so
//! they hold from where it ran (the repository's root for docs/).

use super::plan::Evaluated;
use super::runs::TrainedModel;
use crate::eval::evaluate::EvalFigures;
use crate::eval::step_agreement::{StepAgreement, StepPairs};
use crate::infer::SequencePrediction;
use crate::lie::Pose;
use anyhow::{Context, Result};
use serde::Serialize;
use serde_json::Value;
use std::path::Path;

/// A run has learned odometry when its held-out t_rel and r_rel are both
/// at most this fraction of the mean-motion baseline's.
pub const LEARNED_RATIO: f64 = 0.6;

/// Tangent axes `[rho; phi]` of the camera frame (x right, y down, z forward).
pub const FORWARD: usize = 2;
pub const LATERAL: usize = 0;
pub const YAW: usize = 4;

#[derive(Clone, Debug, Serialize)]
pub struct HeldOut {
    pub t_rel_pct: f64,
    pub r_deg_per_100m: f64,
    pub ate_rmse_m: f64,
    pub baseline_t_rel_pct: f64,
    pub baseline_r_deg_per_100m: f64,
    pub t_ratio: f64,
    pub r_ratio: f64,
}

impl HeldOut {
    pub fn of(model: &EvalFigures, baseline: &EvalFigures) -> HeldOut {
        let (t, r) = (model.pooled.t_rel_pct, model.pooled.r_deg_per_100m);
        let (bt, br) = (baseline.pooled.t_rel_pct, baseline.pooled.r_deg_per_100m);
        HeldOut {
            t_rel_pct: t,
            r_deg_per_100m: r,
            ate_rmse_m: super::table_odometry::mean_ate(model),
            baseline_t_rel_pct: bt,
            baseline_r_deg_per_100m: br,
            t_ratio: t / bt,
            r_ratio: r / br,
        }
    }

    pub fn learned(&self) -> bool {
        self.t_ratio <= LEARNED_RATIO && self.r_ratio <= LEARNED_RATIO
    }
}

/// A figure on the forward, lateral and yaw axes.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct AxisFigures {
    pub forward: Option<f64>,
    pub lateral: Option<f64>,
    pub yaw: Option<f64>,
}

impl AxisFigures {
    fn of(all: &[Option<f64>; 6]) -> Self {
        Self {
            forward: all[FORWARD],
            lateral: all[LATERAL],
            yaw: all[YAW],
        }
    }
}

/// Per axis, the correlation and gain of the predicted against the true
/// steps over every step of `sequences` (ground truth beside each prediction).
pub fn step_agreement(predictions: &[SequencePrediction], gt: &[&[Pose]]) -> StepAgreement {
    let mut pairs = StepPairs::default();
    for (p, g) in predictions.iter().zip(gt) {
        for (k, step) in p.steps.iter().enumerate() {
            pairs.push(&step.pose, &g[k].inverse().compose(&g[k + 1]));
        }
    }
    pairs.agreement()
}

/// The validation line of the run's `metrics.jsonl` at its chosen checkpoint.
fn validation_at(run: &Path, step: Option<u64>) -> Result<Option<Value>> {
    let Some(step) = step else { return Ok(None) };
    let path = run.join("metrics.jsonl");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["step"].as_u64() == Some(step))
        .find_map(|v| v.get("validation").cloned()))
}

#[derive(Clone, Debug, Serialize)]
pub struct RunRecord {
    pub loss: String,
    pub seed: u64,
    pub pairs: u64,
    pub steps: u64,
    pub best_step: Option<u64>,
    /// Which parameters the figures are of (`best` or `final-average`).
    pub evaluated: Evaluated,
    /// Their step: the best's, or the last.
    pub scored_step: Option<u64>,
    pub revision: Option<String>,
    pub run_dir: String,
    pub predictions: String,
    pub checkpoint: Option<String>,
    pub test: HeldOut,
    /// On the test sequences.
    pub step_correlation: AxisFigures,
    /// On the test sequences: the slope of the predicted on the true steps
    /// (under 1 where the network shrinks its steps, as an under-turning yaw).
    pub step_gain: AxisFigures,
    /// The validation of the scored parameters, as the run logged it.
    pub validation: Option<Value>,
    pub validation_step_correlation: Option<AxisFigures>,
    /// Absent for runs logged before validations measured the gain.
    pub validation_step_gain: Option<AxisFigures>,
    /// The same model on the world of an unseen seed.
    pub unseen: Option<HeldOut>,
    pub learned: bool,
}

pub struct RunInputs<'a> {
    pub model: &'a TrainedModel,
    pub pairs_per_step: u64,
    pub predictions: String,
    pub checkpoint: Option<String>,
    pub run_record_dir: String,
    pub test: HeldOut,
    pub test_agreement: StepAgreement,
    pub unseen: Option<HeldOut>,
}

pub fn record(i: RunInputs) -> Result<RunRecord> {
    let m = i.model;
    let config: Option<Value> = std::fs::read_to_string(m.run_dir.join("config.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let revision = config
        .as_ref()
        .and_then(|c| c["git_revision"].as_str())
        .map(str::to_string);
    let validation = validation_at(&m.run_dir, m.scored_step)?;
    let logged = |name: &str| {
        validation.as_ref().and_then(|v| {
            let axes = v[name].as_array()?;
            let all: [Option<f64>; 6] =
                std::array::from_fn(|k| axes.get(k).and_then(Value::as_f64));
            Some(AxisFigures::of(&all))
        })
    };
    let validation_step_correlation = logged("step_correlation");
    let validation_step_gain = logged("step_gain");
    Ok(RunRecord {
        loss: m.loss.clone(),
        seed: m.seed,
        pairs: m.steps * i.pairs_per_step,
        steps: m.steps,
        best_step: m.best_step,
        evaluated: m.evaluated,
        scored_step: m.scored_step,
        revision,
        run_dir: i.run_record_dir,
        predictions: i.predictions,
        checkpoint: i.checkpoint,
        learned: i.test.learned(),
        test: i.test,
        step_correlation: AxisFigures::of(&i.test_agreement.correlation),
        step_gain: AxisFigures::of(&i.test_agreement.gain),
        validation,
        validation_step_correlation,
        validation_step_gain,
        unseen: i.unseen,
    })
}

#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub runs: Vec<RunRecord>,
    /// Ground-truth poses of every sequence of the world.
    pub gt: String,
    pub gt_unseen: Option<String>,
    pub learned_ratio: f64,
    pub every_run_learned: bool,
}

pub fn summary(runs: Vec<RunRecord>, gt: String, gt_unseen: Option<String>) -> Summary {
    Summary {
        every_run_learned: !runs.is_empty() && runs.iter().all(|r| r.learned),
        runs,
        gt,
        gt_unseen,
        learned_ratio: LEARNED_RATIO,
    }
}
