//! `uvo train`: the run prepared (`setup`), the validator loaded
//! (`validation`), then the training loop (`step_loop`) with the odometry
//! task here. Per step: the sampler's batch
//! (decoded and normalised on its own thread while the device works on the
//! previous step) is written, and one submit of the network's plan runs
//! forward, loss, backward, the optimizer's update and the running
//! statistics; one readback brings the loss, its parts, the learning rate,
//! the gradient norm and the skip flag (a non-finite gradient, which the
//! optimizer does not apply).

use super::batch_norm_refresh::BatchNormRefresh;
use super::metrics::MetricsLog;
use super::options::TrainOptions;
use super::run_folder;
use super::setup::{self, Setup};
use super::state::{dropout_seed, TrainState};
use super::step_loop::{run_steps, LoopSchedule, StepReport, TrainTask};
use super::validation::{ValidationResult, Validator};
use super::weight_average::WeightAverage;
use crate::data::sampler::Sampler;
use crate::gpu::Gpu;
use crate::model::network::Network;
use crate::model::{Checkpoint, NetworkConfig};
use crate::ops::optim::OptimizerSettings;
use crate::ops::uvo_loss::LossConfig;
use anyhow::{bail, Result};
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;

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
    validator: Option<Validator>,
) -> Result<TrainOutcome> {
    let Setup {
        cfg,
        run,
        source,
        total,
        network,
        settings,
        loss_cfg,
        warmup_loss,
        mut state,
        average,
        resumed,
        ..
    } = setup;
    let last_path = last_checkpoint_path(&run);
    let mut log = MetricsLog::open(
        &run.join("metrics.jsonl"),
        resumed.as_ref().map(|_| state.step),
    )?;
    let refresh = match opts.bn_refresh_batches {
        0 => None,
        _ if !cfg.batch_norm => bail!("--bn-refresh-batches: the network has no batch norm"),
        n => Some(BatchNormRefresh::draw(&source, n, opts.seed)?),
    };
    let mut task = OdometryTask {
        gpu,
        opts,
        sampler: Sampler::spawn(Arc::new(source), state.sampler_position),
        gt: vec![0f32; opts.batch * opts.seq_len * 16],
        frames_per_step: (opts.batch * opts.seq_len) as f64,
        start_step: state.step,
        total,
        cfg,
        settings,
        loss_cfg,
        warmup_loss,
        network,
        average,
        validator,
        refresh,
        run,
        last_validation: None,
    };
    let schedule = LoopSchedule {
        total_steps: total,
        validate_every: opts.validate_every,
        checkpoint_every: opts.checkpoint_every,
        max_bad_steps: opts.max_bad_steps,
        stop_after: opts.stop_after,
        max_seconds: opts.max_seconds,
        progress: opts.progress,
        rate_key: "frames_per_s",
        last_checkpoint: &last_path,
    };
    let done = run_steps(&mut task, &schedule, &mut state, &mut log)?;
    if let Some(a) = task.average.as_ref().filter(|_| state.step == total) {
        let averaged = a.applied_to(task.network.parameters()?)?;
        let averaged = match &task.refresh {
            Some(r) => r.refreshed(&task.network, averaged)?,
            None => averaged,
        };
        Checkpoint::new(averaged).save(&average_checkpoint_path(&task.run))?;
    }
    Ok(TrainOutcome {
        run_dir: task.run,
        total_steps: total,
        step: state.step,
        applied: state.applied,
        skipped: state.skipped,
        interrupted: done.interrupted,
        seconds: done.seconds,
        frames_per_second: done.items_per_second,
        losses: done.losses,
        last_validation: task.last_validation,
        best_step: state.best_step,
    })
}

/// `uvo train`'s task in the training loop: the odometry network on the
/// sampler's windows, its weight average, validation and checkpoints.
struct OdometryTask<'a> {
    gpu: &'a Arc<Gpu>,
    opts: &'a TrainOptions,
    cfg: NetworkConfig,
    settings: OptimizerSettings,
    loss_cfg: LossConfig,
    warmup_loss: Option<LossConfig>,
    network: Network,
    sampler: Sampler,
    average: Option<WeightAverage>,
    validator: Option<Validator>,
    refresh: Option<BatchNormRefresh>,
    run: PathBuf,
    gt: Vec<f32>,
    frames_per_step: f64,
    start_step: u64,
    total: u64,
    last_validation: Option<ValidationResult>,
}

impl TrainTask for OdometryTask<'_> {
    fn before_step(&mut self, _step: u64, state: &TrainState) -> Result<()> {
        if self.warmup_loss.is_some()
            && state.step == self.opts.mean_warmup
            && state.step > self.start_step
        {
            // The warm-up is over: the same parameters, optimizer state and
            // running statistics, now trained by --loss.
            let ck = self.network.checkpoint()?;
            self.network = setup::training_network(
                self.gpu,
                &self.cfg,
                self.opts,
                self.settings,
                self.loss_cfg,
            )?;
            self.network.load_checkpoint(&ck)?;
        }
        Ok(())
    }

    fn step(&mut self, step: u64, state: &mut TrainState) -> Result<StepReport> {
        let batch = self.sampler.next_batch()?;
        for (i, p) in batch.relative.iter().enumerate() {
            let m = p.to_matrix();
            for r in 0..4 {
                for c in 0..4 {
                    self.gt[i * 16 + r * 4 + c] = m[(r, c)] as f32;
                }
            }
        }
        let network = &self.network;
        network.write_images(&batch.images)?;
        network.write_targets(&self.gt)?;
        network.set_dropout_seed(dropout_seed(self.opts.seed, step))?;
        let lv = network.train_step()?;
        let applied = !lv.skipped;
        if applied {
            if let Some(a) = self.average.as_mut() {
                a.update(&network.compiled().read_params()?)?;
            }
        }
        state.sampler_position = self.sampler.position();
        let frames = self.frames_per_step;
        Ok(StepReport {
            loss: lv.loss,
            applied,
            line: json!({
                "step": step, "loss": lv.loss, "l_inc": lv.l_inc, "l_comp": lv.l_comp, "lr": lv.lr, "grad_norm": lv.grad_norm,
                "nonpd": lv.nonpd, "failed": lv.failed, "applied": applied,
            }),
            items: frames,
            message: Box::new(move |secs| {
                format!(
                    "loss {:.4} (inc {:.4}, comp {:.4}) {:.1} frames/s",
                    lv.loss,
                    lv.l_inc,
                    lv.l_comp,
                    frames / secs.max(1e-9)
                )
            }),
        })
    }

    fn validate(&mut self, step: u64, state: &mut TrainState, log: &mut MetricsLog) -> Result<()> {
        let Some(validator) = self.validator.as_mut() else {
            return Ok(());
        };
        let pairs_seen = step as f64 * self.frames_per_step;
        let raw = self.network.parameters()?;
        let (params, raw) = match self.average.as_ref() {
            Some(a) => (a.applied_to(raw.clone())?, Some(raw)),
            None => (raw, None),
        };
        let params = match &self.refresh {
            Some(r) => r.refreshed(&self.network, params)?,
            None => params,
        };
        let v = validator.keep_if_best(params, raw, step, pairs_seen, state, &self.run, log)?;
        self.last_validation = Some(v);
        Ok(())
    }

    fn save_last(&mut self, state: &TrainState) -> Result<()> {
        run_folder::save_last(&self.run, &self.network, self.average.as_ref(), state)
    }

    fn after_step(&mut self, step: u64, state: &TrainState) -> Result<()> {
        if self.warmup_loss.is_some() && step == self.opts.mean_warmup && step != self.total {
            // Where every loss's run is the same: other losses start here (--from-warmup).
            run_folder::save_warmup_end(&self.run, &self.network, self.average.as_ref(), state)?;
        }
        Ok(())
    }
}
