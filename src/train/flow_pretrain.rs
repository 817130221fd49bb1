//! `uvo pretrain-flow`: trains the encoder with the FlowNetS decoder on
//! ground-truth optical flow (multi-scale EPE, Adam with warm-up + cosine
//! decay and global-norm clipping), and writes the encoder for
//! `uvo train --init-encoder`.
//!
//! Run folder: `config.json` (the options that decide the numbers, the
//! network, the optimizer), `metrics.jsonl` (a line per step: loss, EPE per
//! scale in pixels, pairs seen, pairs/s; a line per validation),
//! `last.safetensors` + `last.json` (for `--resume`: parameters, Adam state,
//! step and batch position; the batches are a pure function of seed and
//! index, so a resumed run continues bit-identically), `encoder.safetensors`
//! (rewritten with every checkpoint).
//!
//! Validation: each held-out pair's flow2 is upsampled bilinearly to the
//! network's input size and multiplied by DIV_FLOW; its endpoint error over
//! the valid pixels is reported next to the zero-flow baseline's on the same
//! pixels (a model that learned nothing scores about the baseline).

use super::flow_data::FlowPairs;
use super::flow_targets::{epe_sums, upsample_bilinear};
use super::metrics::MetricsLog;
use super::options;
use super::revision::git_revision;
use super::run_folder;
use super::state::TrainState;
use super::step_loop::{run_steps, LoopSchedule, StepReport, TrainTask};
use crate::data::sequences::check_sequences;
use crate::gpu::Gpu;
use crate::model::flow_checkpoint::{
    flow_checkpoint_file, flow_checkpoint_from_file, save_encoder,
};
use crate::model::flow_decoder::{flow_sizes, DIV_FLOW, SCALE_NAMES};
use crate::model::flow_network::{init_flow_parameters, FlowBatchData, FlowNet, FlowStep};
use crate::model::{Checkpoint, NetworkConfig};
use crate::ops::optim::{OptimizerSettings, Schedule};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FlowPretrainOptions {
    pub data: PathBuf,
    pub train: Vec<String>,
    pub val: Vec<String>,
    pub preset: String,
    pub out: PathBuf,
    pub steps: u64,
    /// Frame pairs per step.
    pub batch: usize,
    pub lr: f32,
    pub warmup_steps: u32,
    pub final_lr_fraction: f32,
    /// Global gradient-norm clip (0: off).
    pub clip_norm: f32,
    pub seed: u64,
    /// Probability that a pair is mirrored left-right.
    pub mirror_probability: f64,
    /// Scale images and flow of another size to the network's.
    pub resize: bool,
    pub checkpoint_every: u64,
    /// Validate every this many steps (and at the end); 0: only at the end.
    pub validate_every: u64,
    pub max_bad_steps: u32,
    pub resume: bool,
    pub progress: bool,
    pub stop_after: Option<u64>,
    pub max_seconds: Option<f64>,
}

impl FlowPretrainOptions {
    pub fn new(
        data: impl Into<PathBuf>,
        train: Vec<String>,
        val: Vec<String>,
        out: impl Into<PathBuf>,
    ) -> Self {
        Self {
            data: data.into(),
            train,
            val,
            preset: "small".into(),
            out: out.into(),
            steps: 1000,
            batch: 8,
            lr: 1e-4,
            warmup_steps: 50,
            final_lr_fraction: 0.1,
            clip_norm: 5.0,
            seed: 0,
            mirror_probability: 0.5,
            resize: false,
            checkpoint_every: 100,
            validate_every: 200,
            max_bad_steps: 20,
            resume: false,
            progress: false,
            stop_after: None,
            max_seconds: None,
        }
    }

    pub fn validate(&self) -> Result<()> {
        if self.steps == 0 {
            bail!("--steps must be at least 1");
        }
        if self.batch == 0 {
            bail!("--batch must be at least 1");
        }
        options::check_optimizer_options(self.lr, self.clip_norm, self.final_lr_fraction)?;
        options::check_probability("--mirror", self.mirror_probability)?;
        options::check_split(&self.train, &self.val)?;
        options::check_run_options(self.checkpoint_every, self.max_bad_steps, self.max_seconds)
    }
}

/// The options that decide the numbers (what `--resume` must keep).
fn decisive(o: &FlowPretrainOptions) -> serde_json::Value {
    run_folder::decisive_options(o, &[])
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FlowValidation {
    pub pairs: usize,
    pub pixels: usize,
    /// Mean endpoint error (input pixels) of the upsampled flow2 over valid pixels.
    pub epe: f64,
    /// The same for a prediction of zero flow.
    pub zero_flow_epe: f64,
}

#[derive(Clone, Debug)]
pub struct FlowPretrainOutcome {
    pub run_dir: PathBuf,
    pub step: u64,
    pub applied: u64,
    pub skipped: u64,
    pub interrupted: bool,
    pub seconds: f64,
    pub pairs_per_second: f64,
    /// (step, loss) of every applied step of this invocation.
    pub losses: Vec<(u64, f32)>,
    pub last_validation: Option<FlowValidation>,
}

/// `last.safetensors` of a run folder, as for `uvo train`.
pub use super::run_folder::last_checkpoint_path as last_path;

pub fn encoder_path(run: &Path) -> PathBuf {
    run.join("encoder.safetensors")
}

fn save_last(run: &Path, net: &FlowNet, state: &TrainState) -> Result<Checkpoint> {
    let ck = net.checkpoint()?;
    // The encoder first: a kill between the two leaves an older last, which resumes and writes it again.
    save_encoder(&ck.params, &encoder_path(run))?;
    run_folder::write_last(run, flow_checkpoint_file(&ck)?, state)?;
    Ok(ck)
}

/// Held-out EPE of the upsampled flow2 and of zero flow, pooled over pixels.
pub fn validate_flow(
    net: &FlowNet,
    cfg: &NetworkConfig,
    val: &FlowPairs,
) -> Result<FlowValidation> {
    let (h2, w2) = flow_sizes(cfg)[4];
    let (h, w) = (cfg.image_height, cfg.image_width);
    let (mut model, mut zero, mut pixels) = (0.0, 0.0, 0usize);
    let mut first = 0;
    while first < val.pairs.len() {
        let (batch, real) = val.in_order(cfg, first, net.batch);
        net.write_pairs(&batch.pairs)?;
        net.forward()?;
        let flow2 = net.finest_flow()?;
        for (k, &(s, p, _)) in batch.items.iter().take(real).enumerate() {
            let mut up = upsample_bilinear(
                &flow2[k * 2 * h2 * w2..(k + 1) * 2 * h2 * w2],
                2,
                h2,
                w2,
                h,
                w,
            );
            up.iter_mut().for_each(|v| *v *= DIV_FLOW);
            let (m, z, n) = epe_sums(&up, &val.flow_of(s, p, false));
            model += m;
            zero += z;
            pixels += n;
        }
        first += real;
    }
    let mean = |s: f64| {
        if pixels == 0 {
            f64::NAN
        } else {
            s / pixels as f64
        }
    };
    Ok(FlowValidation {
        pairs: val.pairs.len(),
        pixels,
        epe: mean(model),
        zero_flow_epe: mean(zero),
    })
}

pub fn pretrain_flow(gpu: &Arc<Gpu>, opts: &FlowPretrainOptions) -> Result<FlowPretrainOutcome> {
    opts.validate()?;
    check_sequences(&opts.data, &opts.train, "--train")?;
    if !opts.val.is_empty() {
        check_sequences(&opts.data, &opts.val, "--val")?;
    }
    let cfg = NetworkConfig::from_preset_or_file(&opts.preset)
        .with_context(|| format!("--preset {}", opts.preset))?;
    let run = opts.out.clone();
    let last = last_path(&run);
    let fingerprint = run_folder::data_fingerprint(&opts.data, &opts.train);
    let resumed: Option<(Checkpoint, TrainState)> = if opts.resume {
        let (file, state) = run_folder::read_last(&run)?;
        let ck = flow_checkpoint_from_file(&file, &last, &cfg).context("--resume")?;
        run_folder::check_resume_options(&run, &decisive(opts), Some(&fingerprint))?;
        Some((ck, state))
    } else {
        run_folder::refuse_existing_run(&run)?;
        None
    };

    let train = FlowPairs::load(&opts.data, &opts.train, &cfg, opts.resize, "--train")?;
    let val = if opts.val.is_empty() {
        None
    } else {
        Some(FlowPairs::load(
            &opts.data,
            &opts.val,
            &cfg,
            opts.resize,
            "--val",
        )?)
    };
    std::fs::create_dir_all(&run)
        .with_context(|| format!("{}: cannot create the run folder", run.display()))?;
    crate::files::remove_stale_temporaries(&run);

    let settings = OptimizerSettings {
        clip_norm: opts.clip_norm,
        schedule: Schedule {
            warmup_steps: opts.warmup_steps.min(opts.steps as u32),
            total_steps: opts.steps.min(u32::MAX as u64) as u32,
            final_fraction: opts.final_lr_fraction,
        },
        ..OptimizerSettings::adam(opts.lr)
    };
    let net = FlowNet::new(gpu, &cfg, opts.batch, true, Some(settings))?;
    let mut state = match &resumed {
        Some((ck, st)) => {
            net.load_checkpoint(ck)?;
            st.clone()
        }
        None => {
            net.set_parameters(&init_flow_parameters(&cfg, opts.seed)?)?;
            TrainState::fresh(opts.seed)
        }
    };
    if resumed.is_none() {
        let mut config = json!({
            "options": decisive(opts),
            "network": cfg,
            "decoder_deconv_widths": crate::model::flow_decoder::deconv_widths(&cfg),
            "optimizer": settings,
            "train_pairs": train.pairs.len(),
            "git_revision": git_revision(),
            "adapter": { "name": gpu.info.name, "backend": format!("{:?}", gpu.info.backend), "driver": gpu.info.driver },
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
    let mut task = FlowTask {
        opts,
        cfg,
        net,
        train,
        val,
        run,
        last_validation: None,
    };
    let schedule = LoopSchedule {
        total_steps: opts.steps,
        validate_every: opts.validate_every,
        checkpoint_every: opts.checkpoint_every,
        max_bad_steps: opts.max_bad_steps,
        stop_after: opts.stop_after,
        max_seconds: opts.max_seconds,
        progress: opts.progress,
        rate_key: "pairs_per_s",
        last_checkpoint: &last,
    };
    let done = run_steps(&mut task, &schedule, &mut state, &mut log)?;
    Ok(FlowPretrainOutcome {
        run_dir: task.run,
        step: state.step,
        applied: state.applied,
        skipped: state.skipped,
        interrupted: done.interrupted,
        seconds: done.seconds,
        pairs_per_second: done.items_per_second,
        losses: done.losses,
        last_validation: task.last_validation,
    })
}

/// `uvo pretrain-flow`'s task in the training loop: the encoder with the
/// FlowNetS decoder on ground-truth flow.
struct FlowTask<'a> {
    opts: &'a FlowPretrainOptions,
    cfg: NetworkConfig,
    net: FlowNet,
    train: FlowPairs,
    val: Option<FlowPairs>,
    run: PathBuf,
    last_validation: Option<FlowValidation>,
}

impl TrainTask for FlowTask<'_> {
    fn step(&mut self, step: u64, state: &mut TrainState) -> Result<StepReport> {
        let opts = self.opts;
        let b = self.train.batch_at(
            &self.cfg,
            state.sampler_position,
            opts.batch,
            opts.seed,
            opts.mirror_probability,
        );
        self.net.write_batch(&FlowBatchData {
            pairs: &b.pairs,
            targets: b.targets.each_ref().map(|v| v.as_slice()),
            weights: b.weights.each_ref().map(|v| v.as_slice()),
        })?;
        let FlowStep {
            loss,
            epe,
            lr,
            grad_norm,
            skipped,
        } = self.net.train_step()?;
        state.sampler_position += 1;
        let per_scale: serde_json::Map<String, serde_json::Value> = SCALE_NAMES
            .iter()
            .zip(epe)
            .map(|(n, e)| (n.to_string(), json!(e * DIV_FLOW)))
            .collect();
        let pairs = opts.batch as f64;
        Ok(StepReport {
            loss,
            applied: !skipped,
            line: json!({
                "step": step, "loss": loss, "epe_px": per_scale, "pairs_seen": step * opts.batch as u64, "lr": lr, "grad_norm": grad_norm,
                "applied": !skipped,
            }),
            items: pairs,
            message: Box::new(move |secs| {
                format!(
                    "loss {loss:.4}, flow2 EPE {:.3} px, {:.1} pairs/s",
                    epe[4] * DIV_FLOW,
                    pairs / secs.max(1e-9)
                )
            }),
        })
    }

    fn validate(&mut self, step: u64, _state: &mut TrainState, log: &mut MetricsLog) -> Result<()> {
        if let Some(v) = &self.val {
            let r = validate_flow(&self.net, &self.cfg, v)?;
            log.write(&json!({ "step": step, "validation": r, "sequences": self.opts.val }))?;
            self.last_validation = Some(r);
        }
        Ok(())
    }

    fn save_last(&mut self, state: &TrainState) -> Result<()> {
        save_last(&self.run, &self.net, state).map(|_| ())
    }
}
