//! Everything a training run needs before its first step, in the order that
//! lets bad input fail before anything is written: the options and the data
//! checked, the run folder's resume state (or the model to start from), the
//! sampler's windows, the network with its optimizer, the loss and the run
//! state; and, for a fresh run, `config.json`.

use super::options::TrainOptions;
use super::revision::git_revision;
use super::run_folder::{self, last_checkpoint_path};
use super::state::TrainState;
use super::targets::target_statistics;
use super::weight_average::WeightAverage;
use crate::data::cache::CachePolicy;
use crate::data::kitti::Camera;
use crate::data::sampler::{SamplerConfig, WindowSource};
use crate::data::sequences::{check_sequences, open_sequence};
use crate::gpu::Gpu;
use crate::model::network::Network;
use crate::model::params::{param_specs, TARGET_MEAN, TARGET_STD, TARGET_STD_FLOOR};
use crate::model::{Checkpoint, HostTensor, NetworkConfig, Parameters};
use crate::ops::loss_config::{LossConfig, LossKind};
use crate::ops::optim::{OptimizerSettings, Schedule};
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A run ready for its first (or next) step.
pub(super) struct Setup {
    pub cfg: NetworkConfig,
    pub run: PathBuf,
    pub source: WindowSource,
    pub total: u64,
    pub network: Network,
    pub settings: OptimizerSettings,
    /// The loss of the run (`--loss`, `--axis-weights`).
    pub loss_cfg: LossConfig,
    /// The loss of the first `--mean-warmup` steps, when there are any.
    pub warmup_loss: Option<LossConfig>,
    pub state: TrainState,
    /// The moving average of the weights (`--ema-decay`), when the run keeps one.
    pub average: Option<WeightAverage>,
    /// The checkpoint resumed from (or started from, `--from-warmup`), or `None` for a fresh run.
    pub resumed: Option<Checkpoint>,
    /// Started from another run's warm-up (`--from-warmup`): a new run folder.
    pub forked: bool,
    pub fingerprint: String,
}

/// The options that decide the numbers of a run (what --resume must keep).
pub fn decisive(o: &TrainOptions) -> serde_json::Value {
    run_folder::decisive_options(o, &["from_warmup"])
}

/// The trained parameters' names, in the network's order.
fn param_names(cfg: &NetworkConfig) -> Vec<String> {
    param_specs(cfg).into_iter().map(|s| s.name).collect()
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

pub(super) fn prepare(gpu: &Arc<Gpu>, opts: &TrainOptions) -> Result<Setup> {
    opts.validate()?;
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
    let mut resumed_average = None;
    let resumed: Option<(Checkpoint, TrainState)> = if opts.resume {
        let (mut file, state) = run_folder::read_last(&run)?;
        resumed_average =
            WeightAverage::take_from(&mut file, opts.ema_decay, &param_names(&cfg), &last_path)?;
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
    } else if let Some(source) = &opts.from_warmup {
        run_folder::refuse_existing_run(&run)?;
        let path = run_folder::warmup_checkpoint_path(source);
        let (mut file, state) = run_folder::read_state_file(&path, "--from-warmup")?;
        if state.step != opts.mean_warmup {
            bail!(
                "--from-warmup: {} holds step {}, not the end of a {}-step warm-up",
                path.display(),
                state.step,
                opts.mean_warmup
            );
        }
        resumed_average =
            WeightAverage::take_from(&mut file, opts.ema_decay, &param_names(&cfg), &path)?;
        let ck = Checkpoint::from_file(&file, &path)?;
        check_same_network(
            &ck.params.config,
            &cfg,
            &opts.preset,
            &path,
            "--from-warmup",
        )?;
        run_folder::check_warmup_options(source, &decisive(opts), Some(&fingerprint))?;
        Some((ck, state))
    } else {
        run_folder::refuse_existing_run(&run)?;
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
    if let (Some(source), Some((_, state))) = (&opts.from_warmup, &resumed) {
        run_folder::copy_warmup_records(source, &run, state)?;
    }

    let source = window_source(opts, &cfg)?;
    let total = opts.total_steps(source.windows_per_epoch())?;
    if opts.select_after >= total && !opts.val.is_empty() {
        bail!(
            "--select-after {} keeps no validation: the run has {total} steps",
            opts.select_after
        );
    }
    // The training targets' spread: the standardised loss weights and a
    // fresh network's output layer both need it; computed once.
    let fresh_network = resumed.is_none() && init_model.is_none();
    let stats = if opts.standardised_weights()
        || opts.mean_warmup > 0
        || (fresh_network && cfg.standardised_targets)
    {
        Some(
            target_statistics(&source, opts.reverse_probability, opts.mirror_probability)
                .context("--train")?,
        )
    } else {
        None
    };
    let loss_cfg = loss_config(opts, stats.as_ref())?;
    let warmup_loss = match stats.as_ref().filter(|_| opts.mean_warmup > 0) {
        Some((_, std)) => Some(mean_warmup_loss(opts, std)?),
        None => None,
    };
    let settings = OptimizerSettings {
        clip_norm: opts.clip_norm,
        schedule: Schedule {
            warmup_steps: opts.warmup_steps.min(total as u32),
            total_steps: total.min(u32::MAX as u64) as u32,
            final_fraction: opts.final_lr_fraction,
        },
        ..OptimizerSettings::adam(opts.lr)
    };
    // A resumed run past its warm-up goes on with the run's loss.
    let step = resumed.as_ref().map_or(0, |(_, st)| st.step);
    let network = training_network(
        gpu,
        &cfg,
        opts,
        settings,
        loss_at(step, opts, loss_cfg, warmup_loss),
    )?;

    let state = match &resumed {
        Some((ck, st)) => {
            network.load_checkpoint(ck)?;
            st.clone()
        }
        None => {
            let params = match &init_model {
                // A trained network keeps its own target statistics.
                Some(ck) => ck.params.clone(),
                None => fresh_parameters(opts, &cfg, stats.as_ref())?,
            };
            network.set_parameters(&params)?;
            TrainState::fresh(opts.seed)
        }
    };
    let average = match (opts.ema_decay > 0.0, resumed_average) {
        (false, _) => None,
        (true, Some(a)) => Some(a),
        (true, None) if resumed.is_none() => {
            Some(WeightAverage::start(opts.ema_decay, &network.parameters()?))
        }
        (true, None) => bail!(
            "--resume: {} holds no weight average, but the run keeps one (--ema-decay {})",
            last_path.display(),
            opts.ema_decay
        ),
    };
    Ok(Setup {
        cfg,
        run,
        source,
        total,
        network,
        settings,
        loss_cfg,
        warmup_loss,
        state,
        average,
        resumed: resumed.map(|(ck, _)| ck),
        forked: opts.from_warmup.is_some(),
        fingerprint,
    })
}

fn window_source(opts: &TrainOptions, cfg: &NetworkConfig) -> Result<WindowSource> {
    let sampler_cfg = SamplerConfig {
        seq_len: opts.seq_len,
        batch: opts.batch,
        seed: opts.seed,
        stride: 1,
        max_frame_skip: opts.max_frame_skip,
        jitter: opts.jitter,
        reverse_probability: opts.reverse_probability,
        mirror_probability: opts.mirror_probability,
        prefetch: 2,
        turn_balance: opts.turn_balance,
    };
    WindowSource::load(
        &opts.data,
        &opts.train,
        Camera::LeftColour,
        cfg.image_width as u32,
        cfg.image_height as u32,
        &CachePolicy::Off,
        sampler_cfg,
    )
    .context("--train")
}

/// The training network: one plan of forward, `loss`, backward, update and
/// running statistics in one submit.
pub(super) fn training_network(
    gpu: &Arc<Gpu>,
    cfg: &NetworkConfig,
    opts: &TrainOptions,
    settings: OptimizerSettings,
    loss: LossConfig,
) -> Result<Network> {
    Network::training(gpu, cfg, opts.batch, opts.seq_len, loss, settings)
}

/// The loss that trains step `done + 1`: the warm-up's for the first
/// `--mean-warmup` steps, then the run's.
pub(super) fn loss_at(
    done: u64,
    opts: &TrainOptions,
    loss: LossConfig,
    warmup: Option<LossConfig>,
) -> LossConfig {
    match warmup {
        Some(w) if done < opts.mean_warmup => w,
        _ => loss,
    }
}

/// `--mean-warmup`'s loss: the means alone, every axis's squared error in
/// units of its training spread (`mse --axis-weights standardised`), the
/// same for every `--loss`; the covariance half of the outputs is not
/// trained by it.
fn mean_warmup_loss(opts: &TrainOptions, std: &[f64; 6]) -> Result<LossConfig> {
    standardised_loss(
        LossKind::Mse,
        opts.window,
        std,
        "--mean-warmup",
        "so the warm-up's standardised squared error has no weight there",
    )
}

/// `stats`: the training targets' `(mean, std)`, given when the weights are standardised.
fn loss_config(opts: &TrainOptions, stats: Option<&([f64; 6], [f64; 6])>) -> Result<LossConfig> {
    let kind = opts.loss;
    let Some((_, std)) = stats.filter(|_| opts.standardised_weights()) else {
        return Ok(LossConfig::new(kind, opts.window));
    };
    standardised_loss(
        kind,
        opts.window,
        std,
        "--axis-weights standardised",
        "so it has no weight; use --axis-weights deepvo",
    )
}

/// `kind` with every axis weighted by the inverse variance of the training
/// targets; refused (naming `option` and the axis) where an axis never moves.
fn standardised_loss(
    kind: LossKind,
    window: usize,
    std: &[f64; 6],
    option: &str,
    consequence: &str,
) -> Result<LossConfig> {
    // The statistics floor an axis that never moves at TARGET_STD_FLOOR.
    if let Some(axis) = (0..6).find(|&i| !(std[i].is_finite() && std[i] > TARGET_STD_FLOOR)) {
        const AXES: [&str; 6] = ["rho_x", "rho_y", "rho_z", "phi_x", "phi_y", "phi_z"];
        bail!(
            "{option}: the training targets do not spread on {} (standard deviation {:e}), {consequence}",
            AXES[axis],
            std[axis]
        );
    }
    Ok(LossConfig::standardised(kind, window, std))
}

/// A fresh run's parameters: seeded initialisation, the pretrained encoder
/// if one is given, and the training targets' statistics (`stats`, given
/// whenever the config has standardised targets).
fn fresh_parameters(
    opts: &TrainOptions,
    cfg: &NetworkConfig,
    stats: Option<&([f64; 6], [f64; 6])>,
) -> Result<Parameters> {
    let mut params = Parameters::init(cfg, opts.seed)?;
    if let Some(enc) = &opts.init_encoder {
        crate::model::flownets::load_encoder(&mut params, enc)
            .with_context(|| format!("--init-encoder {}", enc.display()))?;
    }
    if cfg.standardised_targets {
        let (mean, std) = stats.expect("computed for a config with standardised targets");
        params.set_buffer(
            TARGET_MEAN,
            HostTensor::new(vec![6], mean.map(|v| v as f32).to_vec()),
        )?;
        params.set_buffer(
            TARGET_STD,
            HostTensor::new(vec![6], std.map(|v| v as f32).to_vec()),
        )?;
    }
    Ok(params)
}

impl Setup {
    /// `config.json` of a fresh run: every option, the network, the
    /// optimizer, the loss weights, the source revision and the adapter.
    pub fn write_config(&self, gpu: &Gpu, opts: &TrainOptions) -> Result<()> {
        let mut config = json!({
            "options": decisive(opts),
            "network": self.cfg,
            "optimizer": self.settings,
            "loss_axis_weights": self.loss_cfg.axis_weights,
            "total_steps": self.total,
            "frames_per_step": opts.batch * opts.seq_len,
            "git_revision": git_revision(),
            "adapter": { "name": gpu.info.name, "backend": format!("{:?}", gpu.info.backend), "driver": gpu.info.driver, "driver_info": gpu.info.driver_info },
            "uvo_version": env!("CARGO_PKG_VERSION"),
        });
        if let Some(w) = self.warmup_loss {
            config["mean_warmup_axis_weights"] = json!(w.axis_weights);
        }
        config[run_folder::DATA_FINGERPRINT_KEY] = json!(self.fingerprint);
        crate::files::write_atomic(
            &self.run.join("config.json"),
            serde_json::to_string_pretty(&config)?.as_bytes(),
        )
    }
}
