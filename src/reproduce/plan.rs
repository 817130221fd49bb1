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
    /// A real GPU: the paper's network and budgets.
    Full,
}

impl Scale {
    pub fn parse(name: &str) -> Result<Scale> {
        match name {
            "micro" => Ok(Scale::Micro),
            "quick" => Ok(Scale::Quick),
            "full" => Ok(Scale::Full),
            other => bail!("--scale {other:?}: expected quick or full (or micro, for tests)"),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Scale::Micro => "micro",
            Scale::Quick => "quick",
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
                world: WorldPlan { seed: 7, train_sequences: 2, val_sequences: 1, test_sequences: 2, frames: 240, loop_sequences: 1, loop_frames: 400 },
                train: TrainPlan { steps: 3, batch: 1, seq_len: 4, window: 3, lr: 1e-3, warmup_steps: 1, validate_every: 0, checkpoint_every: 10 },
                weighting_max_steps: 6,
            },
            Scale::Quick => ScalePlan {
                scale,
                network: quick_network(),
                preset: None,
                rationale: "tiny's widths at 104x32 (a quarter of tiny's pixels, so about four times the frame pairs in the same wall time; \
                            the issue-7 prototype escaped the predict-the-mean plateau at 104x32 but not at 208x64); the budget fits \
                            4 losses x 3 seeds into about half an hour on lavapipe with two cores, far below the tens of thousands of \
                            frame pairs the prototype needed, so the models are barely trained",
                world: WorldPlan { seed: 20260, train_sequences: 6, val_sequences: 1, test_sequences: 3, frames: 300, loop_sequences: 1, loop_frames: 900 },
                train: TrainPlan { steps: 160, batch: 2, seq_len: 8, window: 5, lr: 1e-3, warmup_steps: 16, validate_every: 40, checkpoint_every: 40 },
                weighting_max_steps: 20,
            },
            Scale::Full => ScalePlan {
                scale,
                network: NetworkConfig::paper(),
                preset: Some("paper"),
                rationale: "the paper's network at 416x128, batch 16 x 32 frames, windows up to 5, for a real GPU",
                world: WorldPlan { seed: 20260, train_sequences: 16, val_sequences: 2, test_sequences: 3, frames: 1000, loop_sequences: 2, loop_frames: 1500 },
                train: TrainPlan { steps: 40_000, batch: 16, seq_len: 32, window: 5, lr: 3e-4, warmup_steps: 500, validate_every: 1000, checkpoint_every: 500 },
                weighting_max_steps: 20,
            },
        }
    }
}
