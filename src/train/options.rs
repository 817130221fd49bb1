//! Everything that decides a training run; written to `RUN_DIR/config.json`.

use crate::ops::loss_config::LossKind;
use anyhow::{bail, Result};
use clap::{Args, FromArgMatches};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The per-axis weights of the squared losses (`mse`, `mse-composed`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum AxisWeights {
    /// The spec's DeepVO weights: 1 for translation, 100 for rotation.
    #[default]
    Deepvo,
    /// Every axis by the inverse variance of the training targets.
    Standardised,
}

/// The options of `uvo train`, which are also its command line: each field's
/// flag, help and default are declared here once (`uvo train --help`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Args)]
#[command(allow_negative_numbers = true)]
pub struct TrainOptions {
    /// KITTI-format dataset root (sequences/NN/image_2, poses/NN.txt).
    #[arg(long)]
    pub data: PathBuf,
    /// Training sequences, comma separated (e.g. 00,01,02).
    #[arg(long, required = true, value_delimiter = ',', value_parser = sequence_name)]
    pub train: Vec<String>,
    /// Validation sequences, comma separated (none: no validation, no best.safetensors).
    #[arg(long, value_delimiter = ',', value_parser = sequence_name)]
    pub val: Vec<String>,
    /// Network preset (tiny, small, paper, micro) or a TOML file.
    #[arg(long, default_value = "tiny")]
    pub preset: String,
    /// The training loss.
    #[arg(long, value_parser = loss_kind_parser(), default_value_t = LossKind::Uvo)]
    pub loss: LossKind,
    /// Per-axis weights of the squared losses.
    // Left out of `config.json` when `deepvo`, so runs from before the option resume.
    #[arg(long, value_enum, default_value_t = AxisWeights::Deepvo)]
    #[serde(default, skip_serializing_if = "is_deepvo_weights")]
    pub axis_weights: AxisWeights,
    /// Steps to train (or give --epochs).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Epochs to train: passes over every training window.
    #[arg(long)]
    pub epochs: Option<f64>,
    /// Windows per step.
    #[arg(long, default_value_t = 16)]
    pub batch: usize,
    /// Frame pairs per window.
    #[arg(long, default_value_t = 32)]
    pub seq_len: usize,
    /// Longest composed window of the uvo / mse-composed losses.
    #[arg(long, default_value_t = 5)]
    pub window: usize,
    /// Peak learning rate (Adam).
    #[arg(long, default_value_t = 3e-4)]
    pub lr: f32,
    /// Seed of the initialisation, the window order, augmentation and dropout.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// FlowNetS-layout encoder weights (safetensors), e.g. from `uvo pretrain-flow`.
    #[arg(long)]
    pub init_encoder: Option<PathBuf>,
    /// A whole trained network (a `uvo train` checkpoint or model) to start
    /// from, with a fresh optimiser: fine-tuning, e.g. with another loss.
    #[arg(long)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_model: Option<PathBuf>,
    /// Start from the state another run of the same options but another
    /// `--loss` saved at the end of its `--mean-warmup` (its
    /// `warmup.safetensors`): the warm-up is the same for every loss, so
    /// the run is the one trained from scratch, bit for bit, without the
    /// warm-up's cost.
    #[arg(long, value_name = "RUN")]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_warmup: Option<PathBuf>,
    /// Run folder: config.json, metrics.jsonl, last/best checkpoints.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from last.safetensors.
    #[arg(long)]
    pub resume: bool,
    /// Write `last.safetensors` every this many steps (and at the end).
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: u64,
    /// Validate every this many steps (and at the end); 0: only at the end.
    #[arg(long, default_value_t = 500)]
    pub validate_every: u64,
    /// Global gradient-norm clip (0: off).
    #[arg(long, default_value_t = 5.0)]
    pub clip_norm: f32,
    /// Linear learning-rate warm-up steps; cosine decay to --final-lr-fraction follows.
    #[arg(long = "warmup", default_value_t = 100)]
    pub warmup_steps: u32,
    /// Learning rate at the end of the cosine decay, as a fraction of --lr.
    #[arg(long, default_value_t = 0.1)]
    pub final_lr_fraction: f32,
    /// Photometric jitter strength (0: off).
    #[arg(long, default_value_t = 0.1)]
    pub jitter: f32,
    /// Probability of mirroring a window left-right.
    #[arg(long = "mirror", default_value_t = 0.5)]
    pub mirror_probability: f64,
    /// Probability of playing a window backwards.
    #[arg(long = "reverse", default_value_t = 0.0)]
    pub reverse_probability: f64,
    /// Train the means alone for the first N steps, with every axis's
    /// squared error in units of its training spread (as `--loss mse
    /// --axis-weights standardised`), whatever `--loss` is; then `--loss`.
    // Left out of `config.json` when 0, so runs from before the option resume.
    #[arg(long, default_value_t = 0)]
    #[serde(default, skip_serializing_if = "is_zero")]
    pub mean_warmup: u64,
    /// Largest frame skip: each window takes every s-th frame, s drawn
    /// uniformly from 1..=N (1: consecutive frames only).
    // Left out of `config.json` when 1, so runs from before the option resume.
    #[arg(long, default_value_t = 1)]
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub max_frame_skip: usize,
    /// Draw training windows turn-balanced with this exponent (0: each
    /// window once an epoch): a window's weight is the share of windows
    /// turning at a like rate (octave bins of the mean rotation per step)
    /// to the power -N, so rare sharp corners come up more often; 1 draws
    /// every occupied bin equally often.
    // Left out of `config.json` when 0, so runs from before the option resume.
    #[arg(long, default_value_t = 0.0)]
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub turn_balance: f64,
    /// Validate and keep as best an exponential moving average of the
    /// weights with this decay per step (e.g. 0.995; 0: the raw weights).
    /// The average at the end is also written as `average.safetensors`.
    // Left out of `config.json` when 0, so runs from before the option resume.
    #[arg(long, default_value_t = 0.0)]
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub ema_decay: f64,
    /// Before each validation, estimate the batch-norm running statistics
    /// of the validated weights again over this many fixed training batches
    /// of a draw of their own (0: keep the training's running statistics).
    /// `best.safetensors` and `average.safetensors` hold the estimated ones.
    // Left out of `config.json` when 0, so runs from before the option resume.
    #[arg(long, default_value_t = 0)]
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub bn_refresh_batches: usize,
    /// Keep as best only validations after this step (0: any; with
    /// `--mean-warmup`, never one of the warm-up's), so the kept model has
    /// trained some time with its own loss. Validations before it are logged.
    // Left out of `config.json` when 0, so runs from before the option resume.
    #[arg(long, default_value_t = 0)]
    #[serde(default, skip_serializing_if = "is_zero")]
    pub select_after: u64,
    /// Stop after this many NaN/Inf steps in a row.
    #[arg(long, default_value_t = 20)]
    pub max_bad_steps: u32,
    /// Scale images of another size to the network's input size.
    #[arg(long)]
    pub resize: bool,
    /// A progress bar on stderr (`--quiet`: none).
    #[arg(long = "quiet", action = clap::ArgAction::SetFalse)]
    pub progress: bool,
    /// Behave as if interrupted after this step (tests of --resume).
    #[arg(long, hide = true)]
    pub stop_after: Option<u64>,
    /// Stop (checkpoint and exit, as on Ctrl-C) once this many seconds have passed.
    #[arg(long)]
    pub max_seconds: Option<f64>,
}

/// `--loss`: the engine's four losses by name, each with its `--help` line
/// (the engine's `LossKind` knows no command line).
fn loss_kind_parser() -> impl clap::builder::TypedValueParser<Value = LossKind> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    PossibleValuesParser::new([
        PossibleValue::new("mse").help("DeepVO's squared error per step"),
        PossibleValue::new("nll").help("The incremental negative log-likelihood per step"),
        PossibleValue::new("mse-composed")
            .help("Squared errors per step and on every composed window"),
        PossibleValue::new("uvo")
            .help("The paper's: incremental NLL plus the NLL of composed windows"),
    ])
    .map(|name| LossKind::parse(&name).expect("a possible value is a loss"))
}

/// A sequence name of a comma-separated list, trimmed.
fn sequence_name(text: &str) -> std::result::Result<String, String> {
    let name = text.trim();
    if name.is_empty() {
        return Err("an empty sequence name (list them as 00,01,02)".into());
    }
    Ok(name.to_string())
}

impl TrainOptions {
    /// The command line's defaults for a run of `train` (and `val`) in
    /// `data`, written to `out`, without a progress bar.
    pub fn new(
        data: impl Into<PathBuf>,
        train: Vec<String>,
        val: Vec<String>,
        out: impl Into<PathBuf>,
    ) -> Self {
        let command = Self::augment_args(clap::Command::new("train"));
        let matches = command
            .try_get_matches_from(["train", "--data", ".", "--train", "00", "--out", "."])
            .expect("the required options alone parse");
        let defaults = Self::from_arg_matches(&matches).expect("the defaults are options");
        Self {
            data: data.into(),
            train,
            val,
            out: out.into(),
            progress: false,
            ..defaults
        }
    }

    /// Whether the squared losses weigh each axis by the inverse variance of
    /// the training targets (else the spec's DeepVO weights).
    pub fn standardised_weights(&self) -> bool {
        self.axis_weights == AxisWeights::Standardised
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
        if self.standardised_weights() && self.loss.is_nll() {
            bail!("--axis-weights standardised weighs the squared losses (mse, mse-composed); --loss {} has none", self.loss);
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
        check_optimizer_options(self.lr, self.clip_norm, self.final_lr_fraction)?;
        if !(self.jitter.is_finite() && self.jitter >= 0.0) {
            bail!("--jitter must be 0 (off) or positive, got {}", self.jitter);
        }
        if !(0.0..1.0).contains(&self.ema_decay) {
            bail!(
                "--ema-decay must lie in [0, 1) (0: no average), got {}",
                self.ema_decay
            );
        }
        if let Some(steps) = self.steps {
            if self.select_after >= steps && !self.val.is_empty() {
                bail!(
                    "--select-after {} keeps no validation: --steps is {steps}",
                    self.select_after
                );
            }
        }
        if self.from_warmup.is_some() && self.mean_warmup == 0 {
            bail!("--from-warmup needs --mean-warmup: it starts where the warm-up ends");
        }
        if self.from_warmup.is_some() && self.resume {
            bail!("--from-warmup starts a run and --resume continues one; give one of them");
        }
        if !(self.turn_balance.is_finite() && self.turn_balance >= 0.0) {
            bail!(
                "--turn-balance must be a number at least 0 (got {})",
                self.turn_balance
            );
        }
        if self.max_frame_skip == 0 {
            bail!("--max-frame-skip must be at least 1 (1: consecutive frames)");
        }
        check_probability("--mirror", self.mirror_probability)?;
        check_probability("--reverse", self.reverse_probability)?;
        check_run_options(self.checkpoint_every, self.max_bad_steps, self.max_seconds)?;
        Ok(())
    }
}

/// The optimizer's options of both trainers (`--lr`, `--clip-norm`,
/// `--final-lr-fraction`).
pub fn check_optimizer_options(lr: f32, clip_norm: f32, final_lr_fraction: f32) -> Result<()> {
    if !(lr.is_finite() && lr > 0.0) {
        bail!("--lr must be positive, got {lr}");
    }
    if !(clip_norm.is_finite() && clip_norm >= 0.0) {
        bail!("--clip-norm must be 0 (off) or positive, got {clip_norm}");
    }
    if !(0.0..=1.0).contains(&final_lr_fraction) {
        bail!("--final-lr-fraction must lie in [0, 1], got {final_lr_fraction}");
    }
    Ok(())
}

/// The training loop's options of both trainers (`--checkpoint-every`,
/// `--max-bad-steps`, `--max-seconds`).
pub fn check_run_options(
    checkpoint_every: u64,
    max_bad_steps: u32,
    max_seconds: Option<f64>,
) -> Result<()> {
    if max_seconds.is_some_and(|s| !(s.is_finite() && s >= 0.0)) {
        bail!("--max-seconds must be a non-negative number of seconds");
    }
    if checkpoint_every == 0 {
        bail!("--checkpoint-every must be at least 1");
    }
    if max_bad_steps == 0 {
        bail!("--max-bad-steps must be at least 1");
    }
    Ok(())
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

fn one() -> usize {
    1
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

fn is_zero_usize(n: &usize) -> bool {
    *n == 0
}

fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

fn is_deepvo_weights(w: &AxisWeights) -> bool {
    *w == AxisWeights::Deepvo
}
