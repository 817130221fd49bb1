//! The training runs of a reproduction, one per loss and seed, each in
//! `DIR/runs/LOSS-seedS`. A finished run whose recorded options match is
//! reused; an unfinished one is resumed; one recorded with other options
//! is started afresh (its folder belongs to this reproduction).

use super::data::DataSplit;
use super::plan::TrainPlan;
use crate::gpu::Gpu;
use crate::ops::loss_config::LossKind;
use crate::train::state::TrainState;
use crate::train::trainer::{best_checkpoint_path, decisive, last_checkpoint_path};
use crate::train::{train, TrainOptions};
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The four losses of Table I, in the paper's order of the methods they stand for.
pub const LOSSES: [LossKind; 4] = [
    LossKind::Mse,
    LossKind::Nll,
    LossKind::MseComposed,
    LossKind::Uvo,
];

#[derive(Clone, Debug, Serialize)]
pub struct TrainedModel {
    pub loss: String,
    pub seed: u64,
    pub run_dir: PathBuf,
    /// `best.safetensors` (by validation t_rel) when there is one, else `last`.
    pub checkpoint: PathBuf,
    pub steps: u64,
    pub best_step: Option<u64>,
    /// Training seconds over every invocation of the run.
    pub train_seconds: f64,
    /// Finished by an earlier `uvo reproduce` and reused as it was.
    pub reused: bool,
    pub command: String,
}

pub fn train_options(
    split: &DataSplit,
    plan: &TrainPlan,
    preset: &str,
    loss: LossKind,
    seed: u64,
    runs_dir: &Path,
) -> TrainOptions {
    let mut o = TrainOptions::new(
        &split.root,
        split.train.clone(),
        split.val.clone(),
        runs_dir.join(format!("{loss}-seed{seed}")),
    );
    o.preset = preset.to_string();
    o.loss = loss;
    o.steps = Some(plan.steps);
    o.batch = plan.batch;
    o.seq_len = plan.seq_len;
    o.window = plan.window;
    o.lr = plan.lr;
    o.warmup_steps = plan.warmup_steps;
    o.validate_every = plan.validate_every;
    o.checkpoint_every = plan.checkpoint_every;
    o.seed = seed;
    o.resize = split.resize;
    o
}

/// The `uvo train` command line with the same options.
pub fn train_command(o: &TrainOptions) -> String {
    format!(
        "uvo train --data {} --train {} --val {} --preset {} --loss {} --steps {} --batch {} --seq-len {} --window {} --lr {} --seed {} \
         --checkpoint-every {} --validate-every {} --clip-norm {} --warmup {} --final-lr-fraction {} --jitter {} --mirror {} --reverse {}{}{}{} --out {}",
        o.data.display(),
        o.train.join(","),
        o.val.join(","),
        o.preset,
        o.loss,
        o.steps.unwrap_or(0),
        o.batch,
        o.seq_len,
        o.window,
        o.lr,
        o.seed,
        o.checkpoint_every,
        o.validate_every,
        o.clip_norm,
        o.warmup_steps,
        o.final_lr_fraction,
        o.jitter,
        o.mirror_probability,
        o.reverse_probability,
        if o.mean_warmup > 0 {
            format!(" --mean-warmup {}", o.mean_warmup)
        } else {
            String::new()
        },
        if o.max_frame_skip > 1 {
            format!(" --max-frame-skip {}", o.max_frame_skip)
        } else {
            String::new()
        },
        if o.resize { " --resize" } else { "" },
        o.out.display()
    )
}

enum Recorded {
    None,
    Other,
    Same { total_steps: u64 },
}

fn recorded(run: &Path, opts: &TrainOptions) -> Result<Recorded> {
    let path = run.join("config.json");
    if !path.is_file() {
        return Ok(Recorded::None);
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let saved: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    if saved.get("options") != Some(&decisive(opts)) {
        return Ok(Recorded::Other);
    }
    let total_steps = saved
        .get("total_steps")
        .and_then(|v| v.as_u64())
        .with_context(|| format!("{}: no total_steps", path.display()))?;
    Ok(Recorded::Same { total_steps })
}

fn finished_model(opts: &TrainOptions, reused: bool) -> Result<TrainedModel> {
    let run = &opts.out;
    let state = TrainState::load(&run.join("last.json"))?;
    let best = best_checkpoint_path(run);
    let checkpoint = if best.is_file() {
        best
    } else {
        last_checkpoint_path(run)
    };
    if !checkpoint.is_file() {
        bail!("{}: the run has no checkpoint", run.display());
    }
    Ok(TrainedModel {
        loss: opts.loss.to_string(),
        seed: opts.seed,
        run_dir: run.clone(),
        checkpoint,
        steps: state.step,
        best_step: state.best_step,
        train_seconds: state.seconds,
        reused,
        command: train_command(opts),
    })
}

/// Trains the run of `opts`, or reuses / resumes what an earlier reproduction left.
pub fn train_or_reuse(gpu: &Arc<Gpu>, opts: &TrainOptions) -> Result<TrainedModel> {
    let run = &opts.out;
    let mut o = opts.clone();
    match recorded(run, opts)? {
        Recorded::Same { total_steps } => {
            let state = TrainState::load(&run.join("last.json")).ok();
            if state.as_ref().is_some_and(|s| s.step >= total_steps) {
                eprintln!("uvo reproduce: reusing the finished run {}", run.display());
                return finished_model(opts, true);
            }
            o.resume = last_checkpoint_path(run).is_file() && state.is_some();
        }
        Recorded::Other => {
            eprintln!(
                "uvo reproduce: {} was trained with other options; training it afresh",
                run.display()
            );
            std::fs::remove_dir_all(run)
                .with_context(|| format!("{}: cannot remove the outdated run", run.display()))?;
        }
        Recorded::None => {}
    }
    if !o.resume && run.exists() {
        // A run that never wrote a checkpoint: nothing to continue.
        std::fs::remove_dir_all(run)
            .with_context(|| format!("{}: cannot remove the unfinished run", run.display()))?;
    }
    eprintln!(
        "uvo reproduce: training {} (loss {}, seed {}, {} steps){}",
        run.display(),
        o.loss,
        o.seed,
        o.steps.unwrap_or(0),
        if o.resume { ", resumed" } else { "" }
    );
    let outcome = train(gpu, &o).with_context(|| format!("training {}", run.display()))?;
    if outcome.interrupted {
        bail!("training {} was interrupted at step {} of {}; run the same `uvo reproduce` again to continue", run.display(), outcome.step, outcome.total_steps);
    }
    finished_model(opts, false)
}
