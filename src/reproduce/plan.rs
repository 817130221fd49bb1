//! What a scale of `uvo reproduce` decides: the network, the world and the
//! training budget shared by every loss and seed (the same for all four, so
//! that Table I compares losses and nothing else).

use crate::model::NetworkConfig;
use anyhow::{bail, Result};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// CI-sized: the micro network, a handful of steps, a tiny world.
    Micro,
    /// Lavapipe on two cores in well under an hour.
    Quick,
    /// The project's training world (18 sequences of 600 frames at 208x64,
    /// read at the `small` network's 104x32) and the recipe chosen in
    /// docs/LEARNING.md: about 100 thousand frame pairs per run, hours on
    /// lavapipe.
    Small,
    /// A real GPU: the paper's network and budgets.
    Full,
}

impl Scale {
    pub fn parse(name: &str) -> Result<Scale> {
        match name {
            "micro" => Ok(Scale::Micro),
            "quick" => Ok(Scale::Quick),
            "small" => Ok(Scale::Small),
            "full" => Ok(Scale::Full),
            other => {
                bail!("--scale {other:?}: expected quick, small or full (or micro, for tests)")
            }
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Scale::Micro => "micro",
            Scale::Quick => "quick",
            Scale::Small => "small",
            Scale::Full => "full",
        }
    }
}

/// The synthetic world of a scale (ignored with `--kitti`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct WorldPlan {
    pub seed: u64,
    pub train_sequences: usize,
    pub val_sequences: usize,
    pub test_sequences: usize,
    pub frames: usize,
    /// Sequences with revisits (`uvo synth --loops`), for Table III.
    pub loop_sequences: usize,
    /// Long enough for revisits at least `LOOP_MIN_GAP` frames apart.
    pub loop_frames: usize,
    /// Rendered at this size (width, height) and scaled to the network's
    /// input when read; `None`: rendered at the network's size.
    pub render_size: Option<(u32, u32)>,
}

/// Which parameters of each finished run the tables score.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Evaluated {
    /// `best.safetensors`: the best validation t_rel (after `--select-after`).
    Best,
    /// `average.safetensors`: the weight average at the run's last step, with
    /// no selection by validation (which is then only logged).
    FinalAverage,
}

impl Evaluated {
    pub fn parse(name: &str) -> Result<Evaluated> {
        match name {
            "best" => Ok(Evaluated::Best),
            "average" => Ok(Evaluated::FinalAverage),
            other => bail!("--evaluate {other:?}: expected best or average"),
        }
    }

    /// How the report names the scored parameters.
    pub fn describe(self) -> &'static str {
        match self {
            Evaluated::Best => "the best by validation t_rel",
            Evaluated::FinalAverage => "the final weight average, chosen by no validation",
        }
    }
}

/// The training budget and hyper-parameters, the same for every loss and seed.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TrainPlan {
    pub steps: u64,
    pub batch: usize,
    pub seq_len: usize,
    pub window: usize,
    pub lr: f32,
    pub warmup_steps: u32,
    pub validate_every: u64,
    pub checkpoint_every: u64,
    pub clip_norm: f32,
    pub final_lr_fraction: f32,
    pub jitter: f32,
    pub mirror_probability: f64,
    /// Steps of the standardised squared error before each loss (`--mean-warmup`).
    pub mean_warmup: u64,
    /// Decay of the weight average that validation scores (`--ema-decay`; 0: none).
    pub ema_decay: f64,
    /// Batches the batch-norm statistics of the validated weights are
    /// estimated over before each validation (`--bn-refresh-batches`; 0: none).
    pub bn_refresh_batches: usize,
    /// The best checkpoint is kept among the validations after this step
    /// only (`--select-after`; 0: any after the warm-up).
    pub select_after: u64,
    /// The squared losses weigh each axis by its inverse training variance
    /// (`--axis-weights standardised`) instead of the spec's DeepVO weights.
    pub standardised_squared_losses: bool,
    /// Every run starts from a flow-pretrained encoder (`--init-encoder`).
    pub needs_encoder: bool,
    /// What the tables score of each run (training is the same either way).
    pub evaluated: Evaluated,
}

impl TrainPlan {
    /// `uvo train`'s defaults for the options the earlier scales did not set
    /// (so that their finished runs are still reused).
    fn with_defaults(
        steps: u64,
        batch: usize,
        seq_len: usize,
        window: usize,
        lr: f32,
        warmup_steps: u32,
        validate_every: u64,
        checkpoint_every: u64,
    ) -> TrainPlan {
        TrainPlan {
            steps,
            batch,
            seq_len,
            window,
            lr,
            warmup_steps,
            validate_every,
            checkpoint_every,
            clip_norm: 5.0,
            final_lr_fraction: 0.1,
            jitter: 0.1,
            mirror_probability: 0.5,
            mean_warmup: 0,
            ema_decay: 0.0,
            bn_refresh_batches: 0,
            select_after: 0,
            standardised_squared_losses: false,
            needs_encoder: false,
            evaluated: Evaluated::Best,
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct ScalePlan {
    pub scale: Scale,
    /// The network; written to `DIR/network.toml` when it is not a preset.
    pub network: NetworkConfig,
    /// The preset name when the network is one.
    pub preset: Option<&'static str>,
    /// Why this network and budget.
    pub rationale: &'static str,
    pub world: WorldPlan,
    pub train: TrainPlan,
    /// Longest window of the weighting figure.
    pub weighting_max_steps: usize,
    /// The seeds are `first_seed`, `first_seed + 1`, ...
    pub first_seed: u64,
}

/// The `quick` network: `tiny`'s widths at half its input size (104x32).
/// A quarter of the pixels is about a quarter of the convolution work per
/// frame pair, so the same wall time buys about four times the samples; the
/// PyTorch prototype of issue 7 also left the predict-the-mean plateau at
/// 104x32 and not at 208x64.
pub fn quick_network() -> NetworkConfig {
    NetworkConfig {
        image_height: 32,
        image_width: 104,
        ..NetworkConfig::tiny()
    }
}

impl ScalePlan {
    pub fn new(scale: Scale) -> ScalePlan {
        match scale {
            Scale::Micro => ScalePlan {
                scale,
                network: NetworkConfig::micro(),
                preset: Some("micro"),
                rationale: "CI-sized end-to-end check of the pipeline; the numbers mean nothing",
                world: WorldPlan { seed: 7, train_sequences: 2, val_sequences: 1, test_sequences: 2, frames: 240, loop_sequences: 1, loop_frames: 400, render_size: None },
                train: TrainPlan::with_defaults(3, 1, 4, 3, 1e-3, 1, 0, 10),
                weighting_max_steps: 6,
                first_seed: 0,
            },
            Scale::Quick => ScalePlan {
                scale,
                network: quick_network(),
                preset: None,
                rationale: "tiny's widths at 104x32 (a quarter of tiny's pixels, so about four times the frame pairs in the same wall time; \
                            the issue-7 prototype escaped the predict-the-mean plateau at 104x32 but not at 208x64); the budget fits \
                            4 losses x 3 seeds into about half an hour on lavapipe with two cores, far below the tens of thousands of \
                            frame pairs the prototype needed, so the models are barely trained",
                world: WorldPlan { seed: 20260, train_sequences: 6, val_sequences: 1, test_sequences: 3, frames: 300, loop_sequences: 1, loop_frames: 900, render_size: None },
                train: TrainPlan::with_defaults(160, 2, 8, 5, 1e-3, 16, 40, 40),
                weighting_max_steps: 20,
                first_seed: 0,
            },
            Scale::Small => ScalePlan {
                scale,
                network: NetworkConfig::small(),
                preset: Some("small"),
                rationale: "the bundled model's network (small, 104x32) on the project's training world, from the flow-pretrained \
                            encoder, with the recipe chosen in docs/LEARNING.md: 800 steps of the standardised \
                            squared error before every loss, then the loss; batch 8 x 8 pairs, 1600 steps (102 400 frame pairs), lr 1e-3 \
                            with a cosine decay to a tenth, no jitter, validation of an exponential moving average of the weights \
                            with its batch-norm statistics estimated again over 32 fixed training batches, the best of \
                            the validations after step 1200 kept and logged, and the tables scoring each run's final weight \
                            average (no selection by validation: the fourth recipe of docs/LEARNING.md)",
                world: WorldPlan { seed: 1, train_sequences: 12, val_sequences: 2, test_sequences: 4, frames: 600, loop_sequences: 2, loop_frames: 1200, render_size: Some((208, 64)) },
                train: TrainPlan {
                    jitter: 0.0,
                    mean_warmup: 800,
                    ema_decay: 0.995,
                    bn_refresh_batches: 32,
                    select_after: 1200,
                    standardised_squared_losses: true,
                    needs_encoder: true,
                    evaluated: Evaluated::FinalAverage,
                    ..TrainPlan::with_defaults(1600, 8, 8, 5, 1e-3, 50, 80, 40)
                },
                weighting_max_steps: 20,
                first_seed: 1,
            },
            Scale::Full => ScalePlan {
                scale,
                network: NetworkConfig::paper(),
                preset: Some("paper"),
                rationale: "the paper's network at 416x128, batch 16 x 32 frames, windows up to 5, for a real GPU",
                world: WorldPlan { seed: 20260, train_sequences: 16, val_sequences: 2, test_sequences: 3, frames: 1000, loop_sequences: 2, loop_frames: 1500, render_size: None },
                train: TrainPlan::with_defaults(40_000, 16, 32, 5, 3e-4, 500, 1000, 500),
                weighting_max_steps: 20,
                first_seed: 0,
            },
        }
    }
}
