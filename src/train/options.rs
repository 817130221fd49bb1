//! Everything that decides a training run; written to `RUN_DIR/config.json`.

use crate::ops::loss_config::LossKind;
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TrainOptions {
    pub data: PathBuf,
    pub train: Vec<String>,
    pub val: Vec<String>,
    /// `tiny`, `paper`, `micro` or a TOML file.
    pub preset: String,
    /// `uvo`, `mse`, `nll` or `mse-composed`.
    pub loss: String,
    /// Per-axis weights of the squared losses (`mse`, `mse-composed`):
    /// `deepvo` (the spec's, rotation x100) or `standardised` (every axis by
    /// the inverse variance of the training targets). Left out of
    /// `config.json` when `deepvo`, so runs from before the option resume.
    #[serde(default = "deepvo_weights", skip_serializing_if = "is_deepvo_weights")]
    pub axis_weights: String,
    pub steps: Option<u64>,
    pub epochs: Option<f64>,
    pub batch: usize,
    pub seq_len: usize,
    pub window: usize,
    pub lr: f32,
    pub seed: u64,
    pub init_encoder: Option<PathBuf>,
    /// A whole trained network (a `uvo train` checkpoint or model) to start
    /// from, with a fresh optimiser: fine-tuning, e.g. with another loss.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_model: Option<PathBuf>,
    pub out: PathBuf,
    pub resume: bool,
    /// Write `last.safetensors` every this many steps (and at the end).
    pub checkpoint_every: u64,
    /// Validate every this many steps (and at the end); 0: only at the end.
    pub validate_every: u64,
    /// Global gradient-norm clip (0: off).
    pub clip_norm: f32,
    /// Linear learning-rate warm-up steps; cosine decay to `final_lr_fraction` follows.
    pub warmup_steps: u32,
    pub final_lr_fraction: f32,
    /// Sampler augmentation.
    pub jitter: f32,
    pub mirror_probability: f64,
    pub reverse_probability: f64,
    /// Stop after this many NaN/Inf steps in a row.
    pub max_bad_steps: u32,
    /// Scale images of another size to the network's.
    pub resize: bool,
    pub progress: bool,
    /// Behave as if interrupted after this step (tests of --resume).
    pub stop_after: Option<u64>,
    /// Stop (checkpoint and exit, as on Ctrl-C) once this many seconds have passed.
    pub max_seconds: Option<f64>,
}

impl TrainOptions {
    pub fn new(
        data: impl Into<PathBuf>,
        train: Vec<String>,
        val: Vec<String>,
        out: impl Into<PathBuf>,
    ) -> Self {
        Self {
            data: data.into(),
            train,
            val,
            preset: "tiny".into(),
            loss: "uvo".into(),
            axis_weights: deepvo_weights(),
            steps: None,
            epochs: None,
            batch: 16,
            seq_len: 32,
            window: 5,
            lr: 3e-4,
            seed: 0,
            init_encoder: None,
            init_model: None,
            out: out.into(),
            resume: false,
            checkpoint_every: 100,
            validate_every: 500,
            clip_norm: 5.0,
            warmup_steps: 100,
            final_lr_fraction: 0.1,
            jitter: 0.1,
            mirror_probability: 0.5,
            reverse_probability: 0.0,
            max_bad_steps: 20,
            resize: false,
            progress: false,
            stop_after: None,
            max_seconds: None,
        }
    }

    pub fn loss_kind(&self) -> Result<LossKind> {
        LossKind::parse(&self.loss).ok_or_else(|| {
            anyhow::anyhow!(
                "--loss {:?}: expected uvo, mse, nll or mse-composed",
                self.loss
            )
        })
    }

    /// Whether the squared losses weigh each axis by the inverse variance of
    /// the training targets (else the spec's DeepVO weights).
    pub fn standardised_weights(&self) -> Result<bool> {
        match self.axis_weights.as_str() {
            "deepvo" => Ok(false),
            "standardised" => Ok(true),
            other => bail!("--axis-weights {other:?}: expected deepvo or standardised"),
        }
    }

    /// Total steps from `--steps` or `--epochs` (windows per epoch / batch).
    pub fn total_steps(&self, windows_per_epoch: usize) -> Result<u64> {
        match (self.steps, self.epochs) {
            (Some(_), Some(_)) => bail!("give --steps or --epochs, not both"),
            (Some(0), _) => bail!("--steps must be at least 1"),
            (Some(s), None) => Ok(s),
            (None, Some(e)) if !(e.is_finite() && e > 0.0) => {
                bail!("--epochs must be positive, got {e}")
            }
            (None, Some(e)) => Ok(((e * windows_per_epoch as f64) / self.batch as f64)
                .ceil()
                .max(1.0) as u64),
            (None, None) => bail!("give --steps N or --epochs E"),
        }
    }

    /// Checks every option that needs no file or adapter (run before either is opened).
    pub fn validate(&self) -> Result<()> {
        let kind = self.loss_kind()?;
        if self.standardised_weights()? && kind.is_nll() {
            bail!("--axis-weights standardised weighs the squared losses (mse, mse-composed); --loss {} has none", kind.name());
        }
        if self.init_model.is_some() && self.init_encoder.is_some() {
            bail!(
                "give --init-model or --init-encoder, not both (a model already holds its encoder)"
            );
        }
        check_split(&self.train, &self.val)?;
        if self.batch == 0 || self.seq_len == 0 {
            bail!("--batch and --seq-len must be at least 1");
        }
        if self.window == 0 {
            bail!("--window must be at least 1");
        }
        if self.steps == Some(0) {
            bail!("--steps must be at least 1");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            bail!("--lr must be positive, got {}", self.lr);
        }
        if !(self.clip_norm.is_finite() && self.clip_norm >= 0.0) {
            bail!(
                "--clip-norm must be 0 (off) or positive, got {}",
                self.clip_norm
            );
        }
        if !(0.0..=1.0).contains(&self.final_lr_fraction) {
            bail!(
                "--final-lr-fraction must lie in [0, 1], got {}",
                self.final_lr_fraction
            );
        }
        if !(self.jitter.is_finite() && self.jitter >= 0.0) {
            bail!("--jitter must be 0 (off) or positive, got {}", self.jitter);
        }
        check_probability("--mirror", self.mirror_probability)?;
        check_probability("--reverse", self.reverse_probability)?;
        if self
            .max_seconds
            .is_some_and(|s| !(s.is_finite() && s >= 0.0))
        {
            bail!("--max-seconds must be a non-negative number of seconds");
        }
        if self.checkpoint_every == 0 {
            bail!("--checkpoint-every must be at least 1");
        }
        if self.max_bad_steps == 0 {
            bail!("--max-bad-steps must be at least 1");
        }
        Ok(())
    }
}

/// A probability option (`--mirror`, `--reverse`) lies in [0, 1].
pub fn check_probability(flag: &str, p: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&p) {
        bail!("{flag} must be a probability in [0, 1], got {p}");
    }
    Ok(())
}

/// No sequence twice in `--train` or `--val`, and none in both: a
/// validation sequence that is also trained on would choose the best
/// checkpoint on training data.
pub fn check_split(train: &[String], val: &[String]) -> Result<()> {
    for (flag, list) in [("--train", train), ("--val", val)] {
        if let Some((i, n)) = list
            .iter()
            .enumerate()
            .find(|(i, n)| list[..*i].contains(n))
        {
            bail!(
                "{flag}: sequence {n:?} is listed twice (positions {} and {})",
                list.iter().position(|m| m == n).unwrap_or(0) + 1,
                i + 1
            );
        }
    }
    if let Some(n) = val.iter().find(|n| train.contains(n)) {
        bail!("--val: sequence {n:?} is also in --train; validation must be held out (choose other --val sequences)");
    }
    Ok(())
}

fn deepvo_weights() -> String {
    "deepvo".into()
}

fn is_deepvo_weights(w: &String) -> bool {
    w == "deepvo"
}
