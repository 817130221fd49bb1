//! What of a reproduction is kept beside its report, small enough for a
//! repository: each run's `config.json`, `metrics.jsonl` and `last.json` in
//! `DIR/runs/LOSS-seedS/` (with `--runs` elsewhere, the checkpoints stay
//! there), the `uvo` runs' chosen parameters (no optimizer state), and the
//! ground-truth poses every figure is scored against.

use super::plan::Evaluated;
use super::runs::TrainedModel;
use crate::data::kitti::pose_path;
use crate::files::write_atomic;
use crate::train::run_folder::{average_checkpoint_path, best_checkpoint_path};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

fn copy(from: &Path, to: &Path) -> Result<()> {
    let bytes = std::fs::read(from).with_context(|| format!("{}: cannot read", from.display()))?;
    write_atomic(to, &bytes)
}

/// Copies the run's record (`config.json`, `metrics.jsonl`, `last.json`)
/// into `records/LOSS-seedS` (unless it is that folder) and returns the
/// checkpoint the tables use: for the uvo loss the copy of its scored
/// parameters kept there, else the run's own (none for a run known only from its record).
pub fn keep_record(m: &TrainedModel, records: &Path) -> Result<Option<PathBuf>> {
    let dir = records.join(m.run_name());
    if std::path::absolute(&m.run_dir)? == std::path::absolute(&dir)? {
        return Ok(m.checkpoint.clone());
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    for f in ["config.json", "metrics.jsonl", "last.json"] {
        copy(&m.run_dir.join(f), &dir.join(f))?;
    }
    let Some(checkpoint) = m.checkpoint.as_ref().filter(|_| m.loss == "uvo") else {
        return Ok(m.checkpoint.clone());
    };
    // The scored parameters under the name they have in the run:
    // best.safetensors and average.safetensors hold no optimizer state; a
    // run without validation has only last, whose parameters are kept alone
    // as its best.
    let kept = match m.evaluated {
        Evaluated::Best => best_checkpoint_path(&dir),
        Evaluated::FinalAverage => average_checkpoint_path(&dir),
    };
    let ck = crate::model::Checkpoint::load(checkpoint)?;
    crate::model::Checkpoint::new(ck.params).save(&kept)?;
    Ok(Some(kept))
}

/// Copies the ground-truth poses of `sequences` into `to/NN.txt`.
pub fn copy_ground_truth(root: &Path, sequences: &[String], to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("{}: cannot create", to.display()))?;
    for name in sequences {
        copy(&pose_path(root, name), &to.join(format!("{name}.txt")))?;
    }
    Ok(())
}
