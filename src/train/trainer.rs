//! The step loop. Per step: the sampler's batch is written, the network's
//! recorded forward runs, the loss kernels give the loss and its gradient
//! with respect to the 12 outputs per step (read back: the few scalars and
//! `B x L x 12` gradients the NaN/Inf check needs), then the recorded
//! backward and optimizer update run in one submit.

use super::interrupt;
use super::metrics::MetricsLog;
use super::options::TrainOptions;
use super::revision::git_revision;
use super::run_folder;
use super::state::{dropout_seed, TrainState};
use super::targets::target_statistics;
use super::validation::{validate, ValSequence, ValidationResult};
use crate::data::cache::CachePolicy;
use crate::data::kitti::pose_path;
use crate::data::kitti::Camera;
use crate::data::sampler::{Sampler, SamplerConfig, WindowSource};
use crate::data::sequences::{check_sequences, open_sequence, sequence_frames};
use crate::gpu::Gpu;
use crate::infer::baseline::mean_relative_pose;
use crate::infer::Predictor;
use crate::lie::pose_file::read_poses;
use crate::lie::Pose;
use crate::model::network::{Network, NetworkOptions};
use crate::model::params::{TARGET_MEAN, TARGET_STD};
use crate::model::{Checkpoint, HostTensor, NetworkConfig, Parameters};
use crate::ops::loss_config::LossConfig;
use crate::ops::optim::{OptimizerSettings, Schedule, SCALAR_GRAD_NORM, SCALAR_LR};
use crate::ops::uvo_loss::{LossPlan, UvoLoss};
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Steps of validation-sequence inference per network call.
const VALIDATION_CHUNK: usize = 32;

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

pub use super::run_folder::last_checkpoint_path;
pub fn best_checkpoint_path(run: &Path) -> PathBuf {
    run.join("best.safetensors")
}

/// The options that decide the numbers of a run (what --resume must keep).
pub fn decisive(o: &TrainOptions) -> serde_json::Value {
    let mut v = serde_json::to_value(o).expect("options serialise");
    for k in ["resume", "progress", "stop_after", "max_seconds"] {
        v.as_object_mut().expect("object").remove(k);
    }
    v
}

/// Refuses a checkpoint (`what` names the option it came from) of another
/// network than the preset's.
fn check_same_network(
    saved: &NetworkConfig,
    cfg: &NetworkConfig,
    preset: &str,
    path: &Path,
    what: &str,
) -> Result<()> {
    if saved != cfg {
        bail!(
            "{what}: {} was written for another network config than --preset {preset} (checkpoint: {}x{} input, conv widths {:?}, LSTM {}x{}; preset: {}x{}, {:?}, {}x{})",
            path.display(),
            saved.image_width,
            saved.image_height,
            saved.conv_widths,
            saved.lstm_hidden,
            saved.lstm_layers,
            cfg.image_width,
            cfg.image_height,
            cfg.conv_widths,
            cfg.lstm_hidden,
            cfg.lstm_layers
        );
    }
    Ok(())
}

fn save_last(run: &Path, network: &Network, state: &TrainState) -> Result<Checkpoint> {
    let ck = network.checkpoint()?;
    run_folder::write_last(run, ck.to_file()?, state)?;
    Ok(ck)
}

pub fn train(gpu: &Arc<Gpu>, opts: &TrainOptions) -> Result<TrainOutcome> {
    opts.validate()?;
    let kind = opts.loss_kind()?;
    check_sequences(&opts.data, &opts.train, "--train")?;
    if !opts.val.is_empty() {
        check_sequences(&opts.data, &opts.val, "--val")?;
    }
    let cfg = NetworkConfig::from_preset_or_file(&opts.preset)
        .with_context(|| format!("--preset {}", opts.preset))?;
    for name in opts.train.iter().chain(&opts.val) {
        open_sequence(&opts.data, name, &cfg, opts.resize)?;
    }
    let run = opts.out.clone();
    let last_path = last_checkpoint_path(&run);
    let fingerprint = run_folder::data_fingerprint(&opts.data, &opts.train);

    // Resume state first: a wrong checkpoint fails before any data is read.
    let resumed: Option<(Checkpoint, TrainState)> = if opts.resume {
        let (file, state) = run_folder::read_last(&run)?;
        let ck = Checkpoint::from_file(&file, &last_path)?;
        check_same_network(
            &ck.params.config,
            &cfg,
            &opts.preset,
            &last_path,
            "--resume",
        )?;
        run_folder::check_resume_options(&run, &decisive(opts), Some(&fingerprint))?;
        Some((ck, state))
    } else {
        if last_path.exists() {
            bail!(
                "{} already holds a run ({}); pass --resume to continue it or choose another --out",
                run.display(),
                last_path.display()
            );
        }
        None
    };
    let init_model = match (&resumed, &opts.init_model) {
        (None, Some(path)) => {
            let ck = Checkpoint::load(path)
                .with_context(|| format!("--init-model {}", path.display()))?;
            check_same_network(&ck.params.config, &cfg, &opts.preset, path, "--init-model")?;
            Some(ck)
        }
        _ => None,
    };
    std::fs::create_dir_all(&run)
        .with_context(|| format!("{}: cannot create the run folder", run.display()))?;
    crate::files::remove_stale_temporaries(&run);

    let sampler_cfg = SamplerConfig {
        seq_len: opts.seq_len,
        batch: opts.batch,
        seed: opts.seed,
        stride: 1,
        jitter: opts.jitter,
        reverse_probability: opts.reverse_probability,
        mirror_probability: opts.mirror_probability,
        prefetch: 2,
    };
    let (w, h) = (cfg.image_width as u32, cfg.image_height as u32);
    let source = WindowSource::load(
        &opts.data,
        &opts.train,
        Camera::LeftColour,
        w,
        h,
        &CachePolicy::Off,
        sampler_cfg,
    )
    .context("--train")?;
    let total = opts.total_steps(source.windows_per_epoch())?;

    let mut network = Network::new(
        gpu,
        &cfg,
        opts.batch,
        opts.seq_len,
        NetworkOptions {
            backward: true,
            loss: None,
            dropout: cfg.dropout > 0.0,
        },
    )?;
    let settings = OptimizerSettings {
        clip_norm: opts.clip_norm,
        schedule: Schedule {
            warmup_steps: opts.warmup_steps.min(total as u32),
            total_steps: total.min(u32::MAX as u64) as u32,
            final_fraction: opts.final_lr_fraction,
        },
        ..OptimizerSettings::adam(opts.lr)
    };
    network.attach_optimizer(settings)?;
    let loss_cfg = if opts.standardised_weights()? {
        let (_, std) =
            target_statistics(&source, opts.reverse_probability, opts.mirror_probability)
                .context("--train")?;
        // The statistics floor an axis that never moves at TARGET_STD_FLOOR.
        if let Some(axis) = (0..6)
            .find(|&i| !(std[i].is_finite() && std[i] > crate::model::params::TARGET_STD_FLOOR))
        {
            const AXES: [&str; 6] = ["rho_x", "rho_y", "rho_z", "phi_x", "phi_y", "phi_z"];
            bail!("--axis-weights standardised: the training targets do not spread on {} (standard deviation {:e}), so it has no weight; use --axis-weights deepvo", AXES[axis], std[axis]);
        }
        LossConfig::standardised(kind, opts.window, &std)
    } else {
        LossConfig::new(kind, opts.window)
    };
    let loss = LossPlan::new(gpu, UvoLoss::new(loss_cfg, opts.batch, opts.seq_len)?)?;

    let mut state = match &resumed {
        Some((ck, st)) => {
            network.load_checkpoint(ck)?;
            st.clone()
        }
        None => {
            let params = match &init_model {
                // A trained network keeps its own target statistics.
                Some(ck) => ck.params.clone(),
                None => {
                    let mut params = Parameters::init(&cfg, opts.seed)?;
                    if let Some(enc) = &opts.init_encoder {
                        crate::model::flownets::load_encoder(&mut params, enc)
                            .with_context(|| format!("--init-encoder {}", enc.display()))?;
                    }
                    if cfg.standardised_targets {
                        let (mean, std) = target_statistics(
                            &source,
                            opts.reverse_probability,
                            opts.mirror_probability,
                        )
                        .context("--train")?;
                        params.set_buffer(
                            TARGET_MEAN,
                            HostTensor::new(vec![6], mean.map(|v| v as f32).to_vec()),
                        )?;
                        params.set_buffer(
                            TARGET_STD,
                            HostTensor::new(vec![6], std.map(|v| v as f32).to_vec()),
                        )?;
                    }
                    params
                }
            };
            network.set_parameters(&params)?;
            TrainState {
                step: 0,
                applied: 0,
                sampler_position: 0,
                skipped: 0,
                seed: opts.seed,
                best_score: None,
                best_step: None,
                seconds: 0.0,
            }
        }
    };

    let mut val = Vec::new();
    for name in &opts.val {
        let seq = open_sequence(&opts.data, name, &cfg, opts.resize)?;
        let poses = seq
            .poses_required()
            .with_context(|| format!("--val {name}"))?
            .to_vec();
        val.push(ValSequence {
            name: name.clone(),
            frames: sequence_frames(&seq, &cfg)?,
            poses,
        });
    }
    let mut predictor = if val.is_empty() {
        None
    } else {
        Some(Predictor::new(gpu, &cfg, VALIDATION_CHUNK, None, 0)?)
    };
    let mean_step = if val.is_empty() {
        None
    } else {
        let train_poses: Vec<Vec<Pose>> = opts
            .train
            .iter()
            .map(|n| read_poses(&pose_path(&opts.data, n)))
            .collect::<Result<_>>()?;
        Some(mean_relative_pose(&train_poses)?)
    };

    if resumed.is_none() {
        let mut config = json!({
            "options": decisive(opts),
            "network": cfg,
            "optimizer": settings,
            "loss_axis_weights": loss_cfg.axis_weights,
            "total_steps": total,
            "frames_per_step": opts.batch * opts.seq_len,
            "git_revision": git_revision(),
            "adapter": { "name": gpu.info.name, "backend": format!("{:?}", gpu.info.backend), "driver": gpu.info.driver, "driver_info": gpu.info.driver_info },
            "uvo_version": env!("CARGO_PKG_VERSION"),
        });
        config[run_folder::DATA_FINGERPRINT_KEY] = json!(fingerprint);
        crate::files::write_atomic(
            &run.join("config.json"),
            serde_json::to_string_pretty(&config)?.as_bytes(),
        )?;
    }
    let mut log = MetricsLog::open(
        &run.join("metrics.jsonl"),
        resumed.as_ref().map(|(_, s)| s.step),
    )?;
    interrupt::install();

    let bar = if opts.progress {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} {msg} ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_position(state.step);

    let mut sampler = Sampler::spawn(Arc::new(source), state.sampler_position);
    let mut last_good = match &resumed {
        Some((ck, _)) => ck.clone(),
        None => network.checkpoint()?,
    };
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
        network.set_dropout_seed(dropout_seed(opts.seed, step))?;
        network.forward()?;
        let outputs = network.outputs()?;
        let lv = loss.run(gpu, &outputs, &gt)?;
        let mut ok = lv.loss.is_finite()
            && outputs.iter().all(|v| v.is_finite())
            && lv.grad.iter().all(|g| g.is_finite());
        let (mut lr, mut grad_norm) = (f32::NAN, f32::NAN);
        let mut restored = false;
        if ok {
            network.write_grad_outputs(&lv.grad)?;
            network.backward_and_update()?;
            let sc = network
                .optimizer()
                .context("optimizer attached")?
                .scalars(gpu)?;
            (lr, grad_norm) = (sc[SCALAR_LR], sc[SCALAR_GRAD_NORM]);
            if !grad_norm.is_finite() {
                // The update already ran with a non-finite gradient: go back to the last good state.
                network.load_checkpoint(&last_good)?;
                state.applied = last_good.optimizer.as_ref().map_or(0, |o| o.step);
                ok = false;
                restored = true;
            } else {
                state.applied += 1;
            }
        }
        state.step = step;
        state.sampler_position = sampler.position();
        steps_here += 1;
        let secs = t0.elapsed().as_secs_f64();
        log.write(&json!({
            "step": step, "loss": lv.loss, "l_inc": lv.l_inc, "l_comp": lv.l_comp, "lr": lr, "grad_norm": grad_norm,
            "nonpd": lv.nonpd, "failed": lv.failed, "applied": ok, "restored_last_good": restored,
            "seconds": secs, "frames_per_s": frames_per_step / secs.max(1e-9),
        }))?;
        if ok {
            bad_in_row = 0;
            losses.push((step, lv.loss));
        } else {
            bad_in_row += 1;
            state.skipped += 1;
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
        if let Some(pred) = predictor
            .as_mut()
            .filter(|_| at_end || (opts.validate_every > 0 && step % opts.validate_every == 0))
        {
            let params = network.parameters()?;
            let v = validate(pred, &params, &val, mean_step.as_ref())?;
            let better = state.best_score.is_none_or(|b| v.score() < b);
            log.write(&json!({ "step": step, "pairs_seen": step as f64 * frames_per_step, "validation": v, "sequences": opts.val, "best": better }))?;
            if better {
                state.best_score = Some(v.score());
                state.best_step = Some(step);
                Checkpoint::new(params).save(&best_checkpoint_path(&run))?;
            }
            last_validation = Some(v);
        }
        if at_end || step % opts.checkpoint_every == 0 {
            state.seconds = seconds_before + started.elapsed().as_secs_f64();
            last_good = save_last(&run, &network, &state)?;
        }
    }
    if interrupted || state.step == start_step {
        state.seconds = seconds_before + started.elapsed().as_secs_f64();
        save_last(&run, &network, &state)?;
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
