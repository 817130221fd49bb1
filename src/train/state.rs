//! What `--resume` needs beyond the checkpoint: step, sampler position,
//! counters and the best validation so far, in `RUN_DIR/last.json`, written
//! after `last.safetensors` (both atomically) and checked against it.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TrainState {
    /// Steps done (applied or skipped).
    pub step: u64,
    /// Optimizer updates applied (the checkpoint's optimizer step count).
    pub applied: u64,
    /// Batches consumed: the sampler restarts here (its batches are a pure
    /// function of seed and index, so nothing else of it needs saving).
    pub sampler_position: u64,
    pub skipped: u64,
    /// Seed of the dropout masks: step k uses `dropout_seed(seed, k)`, no other RNG state.
    pub seed: u64,
    /// Best validation score so far (t_rel %, or the fallback criterion; lower is better).
    pub best_score: Option<f64>,
    pub best_step: Option<u64>,
    pub seconds: f64,
}

impl TrainState {
    /// The state of a run before its first step.
    pub fn fresh(seed: u64) -> Self {
        Self {
            step: 0,
            applied: 0,
            sampler_position: 0,
            skipped: 0,
            seed,
            best_score: None,
            best_step: None,
            seconds: 0.0,
        }
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        crate::files::write_atomic(path, serde_json::to_string_pretty(self)?.as_bytes())
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| {
            format!(
                "{}: cannot read the training state (needed by --resume)",
                path.display()
            )
        })?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a training state", path.display()))
    }
}

/// The dropout seed of a step: a fixed hash, so resuming needs no RNG state.
pub fn dropout_seed(seed: u64, step: u64) -> u32 {
    let mut x = seed ^ step.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0xd1b5_4a32_d192_ed03;
    x ^= x >> 31;
    x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x ^= x >> 29;
    (x & 0x00ff_ffff) as u32
}
