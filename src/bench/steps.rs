//! The `"steps"` of the benchmark: training-step and inference time per
//! frame pair of whole networks (presets or config files), measured by
//! `model::timing`.

use super::report::StepFigure;
use crate::gpu::Gpu;
use crate::model::{timing, NetworkConfig};
use anyhow::{bail, Context as _, Result};
use std::sync::Arc;

/// Batch, frame pairs per sequence and timed repetitions of one network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepSize {
    pub batch: usize,
    pub steps: usize,
    pub reps: usize,
}

impl StepSize {
    /// The smallest setting that still runs every part of a training step
    /// (two pairs: the consistency loss needs a window of two), timed once.
    pub const QUICK: StepSize = StepSize {
        batch: 1,
        steps: 2,
        reps: 1,
    };

    /// The default for a network: batch 8 x 5 pairs, 3 repetitions (tiny
    /// takes about 20 s on lavapipe); `paper` at batch 2 (its training step
    /// is about 70 times tiny's on lavapipe, some 5 minutes in all there).
    pub fn default_for(preset: &str, quick: bool) -> StepSize {
        if quick {
            return Self::QUICK;
        }
        match preset {
            "paper" => StepSize {
                batch: 2,
                steps: 5,
                reps: 3,
            },
            _ => StepSize {
                batch: 8,
                steps: 5,
                reps: 3,
            },
        }
    }
}

/// One network to time.
#[derive(Clone, Debug)]
pub struct StepCase {
    /// The preset name or config file as given: the report's `"preset"`.
    pub preset: String,
    pub config: NetworkConfig,
    pub size: StepSize,
}

/// Overrides of the default size (from the command line).
#[derive(Clone, Copy, Debug, Default)]
pub struct SizeOverrides {
    pub batch: Option<usize>,
    pub steps: Option<usize>,
    pub reps: Option<usize>,
}

/// Resolves every preset or config file up front, so that a typo is
/// reported before minutes of kernel timing, not after.
pub fn cases(presets: &[String], overrides: SizeOverrides, quick: bool) -> Result<Vec<StepCase>> {
    let mut out = Vec::with_capacity(presets.len());
    for p in presets {
        let p = p.trim();
        if p.is_empty() {
            bail!(
                "--presets: empty name in the list (known presets: {})",
                NetworkConfig::PRESETS.join(", ")
            );
        }
        let config =
            NetworkConfig::from_preset_or_file(p).with_context(|| format!("--presets: {p:?}"))?;
        let d = StepSize::default_for(p, quick);
        let size = StepSize {
            batch: overrides.batch.unwrap_or(d.batch),
            steps: overrides.steps.unwrap_or(d.steps),
            reps: overrides.reps.unwrap_or(d.reps),
        };
        for (name, v) in [
            ("--batch", size.batch),
            ("--steps", size.steps),
            ("--reps", size.reps),
        ] {
            if v == 0 {
                bail!("{name} must be at least 1");
            }
        }
        out.push(StepCase {
            preset: p.to_string(),
            config,
            size,
        });
    }
    Ok(out)
}

/// Times one network: builds its training and inference plans, warms each
/// up once, and reports the medians per frame pair.
pub fn measure(gpu: &Arc<Gpu>, case: &StepCase) -> Result<StepFigure> {
    let s = case.size;
    let t = timing::time_network(gpu, &case.config, s.batch, s.steps, s.reps)
        .with_context(|| format!("timing network {:?}", case.preset))?;
    Ok(StepFigure {
        preset: case.preset.clone(),
        train_ms_per_pair: t.train_ms_per_pair,
        infer_ms_per_pair: t.infer_ms_per_pair,
        batch: t.batch,
        pairs_per_sequence: t.steps,
        reps: t.reps,
        parameters: t.parameters,
        train_peak_bytes: t.train_memory_bytes,
        infer_peak_bytes: t.infer_memory_bytes,
    })
}
