//! `uvo train`: the run prepared (`setup`), the validator loaded
//! (`validation`), then the step loop here. Per step: the sampler's batch
//! (decoded and normalised on its own thread while the device works on the
//! previous step) is written, and one submit of the network's plan runs
//! forward, loss, backward, the optimizer's update and the running
//! statistics; one readback brings the loss, its parts, the learning rate,
//! the gradient norm and the skip flag (a non-finite gradient, which the
//! optimizer does not apply).

use super::batch_norm_refresh::BatchNormRefresh;
use super::interrupt;
use super::metrics::MetricsLog;
use super::options::TrainOptions;
use super::progress;
use super::run_folder;
use super::setup::{self, Setup};
use super::state::dropout_seed;
use super::validation::{ValidationResult, Validator};
use crate::data::sampler::Sampler;
use crate::gpu::Gpu;
use crate::model::Checkpoint;
use anyhow::{bail, Result};
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct TrainOutcome {
    pub run_dir: PathBuf,
    pub total_steps: u64,
    /// Last step done (applied or skipped).
    pub step: u64,
    pub applied: u64,
    pub skipped: u64,
    /// Stopped by SIGINT/SIGTERM (or `stop_after`) before `total_steps`.
    pub interrupted: bool,
    /// Seconds of this invocation and frame pairs per second in it.
    pub seconds: f64,
    pub frames_per_second: f64,
    /// (step, loss) of every applied step of this invocation.
    pub losses: Vec<(u64, f32)>,
    pub last_validation: Option<ValidationResult>,
    pub best_step: Option<u64>,
}

pub use super::run_folder::{average_checkpoint_path, best_checkpoint_path, last_checkpoint_path};

pub use super::setup::decisive;

pub fn train(gpu: &Arc<Gpu>, opts: &TrainOptions) -> Result<TrainOutcome> {
    let setup = setup::prepare(gpu, opts)?;
    let validator = Validator::prepare(gpu, opts, &setup.cfg)?;
    if setup.resumed.is_none() || setup.forked {
        setup.write_config(gpu, opts)?;
    }
    step_loop(gpu, opts, setup, validator)
}

/// The steps from the run state's to the last (or to an interruption),
/// with validation and checkpoints on their schedules.
fn step_loop(
    gpu: &Arc<Gpu>,
    opts: &TrainOptions,
    setup: Setup,
    mut validator: Option<Validator>,
) -> Result<TrainOutcome> {
    let Setup {
        cfg,
        run,
        source,
        total,
        mut network,
        settings,
        loss_cfg,
        warmup_loss,
        mut state,
        mut average,
        resumed,
        ..
    } = setup;
    let last_path = last_checkpoint_path(&run);
    let mut log = MetricsLog::open(
        &run.join("metrics.jsonl"),
        resumed.as_ref().map(|_| state.step),
    )?;
    interrupt::install();

    let bar = progress::progress_bar(opts.progress, total, state.step);

    let refresh = match opts.bn_refresh_batches {
        0 => None,
        _ if !cfg.batch_norm => bail!("--bn-refresh-batches: the network has no batch norm"),
        n => Some(BatchNormRefresh::draw(&source, n, opts.seed)?),
    };
    let mut sampler = Sampler::spawn(Arc::new(source), state.sampler_position);
    let frames_per_step = (opts.batch * opts.seq_len) as f64;
    let mut gt = vec![0f32; opts.batch * opts.seq_len * 16];
    let started = Instant::now();
    let seconds_before = state.seconds;
    let mut losses = Vec::new();
    let mut bad_in_row = 0u32;
    let mut interrupted = false;
    let mut last_validation = None;
    let start_step = state.step;
    let mut steps_here = 0u64;

    while state.step < total {
        if interrupt::requested()
            || opts.stop_after.is_some_and(|s| state.step >= s)
            || opts
                .max_seconds
                .is_some_and(|m| started.elapsed().as_secs_f64() >= m)
        {
            interrupted = true;
            break;
        }
        if warmup_loss.is_some() && state.step == opts.mean_warmup && state.step > start_step {
            // The warm-up is over: the same parameters, optimizer state and
            // running statistics, now trained by --loss.
            let ck = network.checkpoint()?;
            network = setup::training_network(gpu, &cfg, opts, settings, loss_cfg)?;
            network.load_checkpoint(&ck)?;
        }
        let step = state.step + 1;
        let t0 = Instant::now();
        let batch = sampler.next_batch()?;
        for (i, p) in batch.relative.iter().enumerate() {
            let m = p.to_matrix();
            for r in 0..4 {
                for c in 0..4 {
                    gt[i * 16 + r * 4 + c] = m[(r, c)] as f32;
                }
            }
        }
        network.write_images(&batch.images)?;
        network.write_targets(&gt)?;
        network.set_dropout_seed(dropout_seed(opts.seed, step))?;
        let lv = network.train_step()?;
        // A non-finite gradient (NaN or Inf in the outputs or the backward)
        // makes the optimizer skip the step on the GPU. A non-finite loss
        // with a finite gradient (windows that failed add none) is applied
        // but still counts as a bad step.
        let applied = !lv.skipped;
        if applied {
            state.applied += 1;
            if let Some(a) = average.as_mut() {
                a.update(&network.compiled().read_params()?)?;
            }
        }
        let ok = applied && lv.loss.is_finite();
        state.step = step;
        state.sampler_position = sampler.position();
        steps_here += 1;
        let secs = t0.elapsed().as_secs_f64();
        log.write(&json!({
            "step": step, "loss": lv.loss, "l_inc": lv.l_inc, "l_comp": lv.l_comp, "lr": lv.lr, "grad_norm": lv.grad_norm,
            "nonpd": lv.nonpd, "failed": lv.failed, "applied": applied,
            "seconds": secs, "frames_per_s": frames_per_step / secs.max(1e-9),
        }))?;
        if ok {
            bad_in_row = 0;
            losses.push((step, lv.loss));
        } else {
            bad_in_row += 1;
            state.skipped += !applied as u64;
            if bad_in_row >= opts.max_bad_steps {
                bar.abandon();
                return Err(super::Diverged::after_bad_steps(bad_in_row, step, &last_path).into());
            }
        }
        bar.set_position(step);
        bar.set_message(format!(
            "loss {:.4} (inc {:.4}, comp {:.4}) {:.1} frames/s",
            lv.loss,
            lv.l_inc,
            lv.l_comp,
            frames_per_step / secs.max(1e-9)
        ));

        let at_end = step == total;
        if let Some(validator) = validator
            .as_mut()
            .filter(|_| at_end || (opts.validate_every > 0 && step % opts.validate_every == 0))
        {
            let pairs_seen = step as f64 * frames_per_step;
            let raw = network.parameters()?;
            let (params, raw) = match average.as_ref() {
                Some(a) => (a.applied_to(raw.clone())?, Some(raw)),
                None => (raw, None),
            };
            let params = match &refresh {
                Some(r) => r.refreshed(&network, params)?,
                None => params,
            };
            let v = validator
                .keep_if_best(params, raw, step, pairs_seen, &mut state, &run, &mut log)?;
            last_validation = Some(v);
        }
        if at_end || step % opts.checkpoint_every == 0 {
            state.seconds = seconds_before + started.elapsed().as_secs_f64();
            run_folder::save_last(&run, &network, average.as_ref(), &state)?;
        }
        if warmup_loss.is_some() && step == opts.mean_warmup && !at_end {
            // Where every loss's run is the same: other losses start here (--from-warmup).
            state.seconds = seconds_before + started.elapsed().as_secs_f64();
            run_folder::save_warmup_end(&run, &network, average.as_ref(), &state)?;
        }
    }
    if interrupted || state.step == start_step {
        state.seconds = seconds_before + started.elapsed().as_secs_f64();
        run_folder::save_last(&run, &network, average.as_ref(), &state)?;
    }
    if let Some(a) = average.as_ref().filter(|_| state.step == total) {
        let averaged = a.applied_to(network.parameters()?)?;
        let averaged = match &refresh {
            Some(r) => r.refreshed(&network, averaged)?,
            None => averaged,
        };
        Checkpoint::new(averaged).save(&average_checkpoint_path(&run))?;
    }
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    Ok(TrainOutcome {
        run_dir: run,
        total_steps: total,
        step: state.step,
        applied: state.applied,
        skipped: state.skipped,
        interrupted,
        seconds,
        frames_per_second: steps_here as f64 * frames_per_step / seconds.max(1e-9),
        losses,
        last_validation,
        best_step: state.best_step,
    })
}
