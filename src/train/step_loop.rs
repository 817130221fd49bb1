//! The training loop both trainers run (`uvo train`, `uvo pretrain-flow`):
//! stop checks (Ctrl-C, `--stop-after`, `--max-seconds`), the step, the
//! applied / skipped counts and the bad-step limit, the metrics line, the
//! progress bar, validation and checkpoints on their schedules, and the
//! checkpoint of an interrupted run. What is trained, how a step runs, what
//! a validation scores and what a checkpoint holds is the task's
//! ([`TrainTask`]).

use super::interrupt;
use super::metrics::MetricsLog;
use super::progress;
use super::state::TrainState;
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

/// One step as the task ran it.
pub struct StepReport {
    pub loss: f32,
    /// The optimizer applied the update (its gradient was finite).
    pub applied: bool,
    /// The step's metrics line (the loop adds `seconds` and the rate).
    pub line: serde_json::Value,
    /// Items trained on (frame pairs), for the rate.
    pub items: f64,
    /// The progress bar's message, given the step's seconds.
    pub message: Box<dyn FnOnce(f64) -> String>,
}

/// What a trainer trains: one step, a validation, a checkpoint.
pub trait TrainTask {
    /// Before step `step` (1-based) is drawn.
    fn before_step(&mut self, _step: u64, _state: &TrainState) -> Result<()> {
        Ok(())
    }
    /// Trains step `step`; `state.sampler_position` is the batch to draw,
    /// and the task advances it.
    fn step(&mut self, step: u64, state: &mut TrainState) -> Result<StepReport>;
    /// Validates after `step` and logs the result.
    fn validate(&mut self, step: u64, state: &mut TrainState, log: &mut MetricsLog) -> Result<()>;
    /// Writes `last.safetensors` and `last.json` (state holds its seconds).
    fn save_last(&mut self, state: &TrainState) -> Result<()>;
    /// After step `step`'s validation and checkpoint (state holds its seconds).
    fn after_step(&mut self, _step: u64, _state: &TrainState) -> Result<()> {
        Ok(())
    }
}

/// When to stop, validate and checkpoint.
pub struct LoopSchedule<'a> {
    pub total_steps: u64,
    /// Validate every this many steps and at the end (0: at the end only).
    pub validate_every: u64,
    pub checkpoint_every: u64,
    pub max_bad_steps: u32,
    pub stop_after: Option<u64>,
    pub max_seconds: Option<f64>,
    pub progress: bool,
    /// The metrics line's key for items per second (`frames_per_s`, `pairs_per_s`).
    pub rate_key: &'static str,
    /// Named in the error of a run stopped by bad steps.
    pub last_checkpoint: &'a Path,
}

/// What one invocation of the loop did.
#[derive(Clone, Debug, Default)]
pub struct LoopOutcome {
    /// Stopped before the last step (Ctrl-C, `--stop-after`, `--max-seconds`).
    pub interrupted: bool,
    /// Steps, seconds and items per second of this invocation.
    pub steps: u64,
    pub seconds: f64,
    pub items_per_second: f64,
    /// (step, loss) of every applied step with a finite loss.
    pub losses: Vec<(u64, f32)>,
}

/// Runs `task` from `state.step` to the last step or an interruption.
pub fn run_steps(
    task: &mut impl TrainTask,
    schedule: &LoopSchedule,
    state: &mut TrainState,
    log: &mut MetricsLog,
) -> Result<LoopOutcome> {
    interrupt::install();
    let bar = progress::progress_bar(schedule.progress, schedule.total_steps, state.step);
    let started = Instant::now();
    let seconds_before = state.seconds;
    let start_step = state.step;
    let mut out = LoopOutcome::default();
    let mut items = 0.0;
    let mut bad_in_row = 0u32;
    let clock = |state: &mut TrainState| {
        state.seconds = seconds_before + started.elapsed().as_secs_f64();
    };
    while state.step < schedule.total_steps {
        if interrupt::requested()
            || schedule.stop_after.is_some_and(|s| state.step >= s)
            || schedule
                .max_seconds
                .is_some_and(|m| started.elapsed().as_secs_f64() >= m)
        {
            out.interrupted = true;
            break;
        }
        let step = state.step + 1;
        task.before_step(step, state)?;
        let t0 = Instant::now();
        let r = task.step(step, state)?;
        // A non-finite gradient makes the optimizer skip the step on the
        // device: nothing changed. A non-finite loss with a finite gradient
        // is applied but still counts as a bad step.
        if r.applied {
            state.applied += 1;
        }
        let ok = r.applied && r.loss.is_finite();
        state.step = step;
        out.steps += 1;
        items += r.items;
        let secs = t0.elapsed().as_secs_f64();
        let mut line = r.line;
        line["seconds"] = secs.into();
        line[schedule.rate_key] = (r.items / secs.max(1e-9)).into();
        log.write(&line)?;
        if ok {
            bad_in_row = 0;
            out.losses.push((step, r.loss));
        } else {
            bad_in_row += 1;
            state.skipped += !r.applied as u64;
            if bad_in_row >= schedule.max_bad_steps {
                bar.abandon();
                return Err(super::Diverged::after_bad_steps(
                    bad_in_row,
                    step,
                    schedule.last_checkpoint,
                )
                .into());
            }
        }
        bar.set_position(step);
        bar.set_message((r.message)(secs));
        let at_end = step == schedule.total_steps;
        if at_end || (schedule.validate_every > 0 && step.is_multiple_of(schedule.validate_every)) {
            task.validate(step, state, log)?;
        }
        if at_end || step.is_multiple_of(schedule.checkpoint_every) {
            clock(state);
            task.save_last(state)?;
        }
        clock(state);
        task.after_step(step, state)?;
    }
    if out.interrupted || state.step == start_step {
        clock(state);
        task.save_last(state)?;
    }
    bar.finish_and_clear();
    out.seconds = started.elapsed().as_secs_f64();
    out.items_per_second = items / out.seconds.max(1e-9);
    Ok(out)
}
