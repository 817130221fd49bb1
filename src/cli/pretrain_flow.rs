//! `uvo pretrain-flow`: the encoder trained with a FlowNetS decoder on
//! ground-truth optical flow, written for `uvo train --init-encoder`
//! (library: `uvo::train::flow_pretrain`).

use std::path::PathBuf;
use uvo::data::sequences::parse_list;
use uvo::gpu::Gpu;
use uvo::train::flow_pretrain::{encoder_path, pretrain_flow, FlowPretrainOptions};

#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct PretrainFlowArgs {
    /// KITTI-format dataset root with ground-truth flow (sequences/NN/flow/, written by `uvo synth --flow`).
    #[arg(long)]
    pub data: PathBuf,
    /// Training sequences, comma separated.
    #[arg(long)]
    pub train: String,
    /// Held-out sequences, comma separated (empty: no validation).
    #[arg(long, default_value = "")]
    pub val: String,
    /// Network preset (small, tiny, paper, micro) or a TOML file: its encoder is trained.
    #[arg(long, default_value = "small")]
    pub preset: String,
    /// Run folder: config.json, metrics.jsonl, last.safetensors, encoder.safetensors.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1000)]
    pub steps: u64,
    /// Frame pairs per step.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Adam learning rate (peak of the warm-up + cosine schedule).
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f32,
    #[arg(long, default_value_t = 50)]
    pub warmup: u32,
    /// Learning rate at the end of the cosine decay, as a fraction of --lr.
    #[arg(long, default_value_t = 0.1)]
    pub final_lr_fraction: f32,
    /// Global gradient-norm clip (0: off).
    #[arg(long, default_value_t = 5.0)]
    pub clip_norm: f32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Probability of mirroring a pair left-right (both frames, u negated).
    #[arg(long, default_value_t = 0.5)]
    pub mirror: f64,
    /// Scale images and flow of another size to the network's input size (vectors scaled too).
    #[arg(long)]
    pub resize: bool,
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: u64,
    /// Validate every N steps (and at the end); 0: only at the end.
    #[arg(long, default_value_t = 200)]
    pub validate_every: u64,
    /// Stop after this many NaN/Inf steps in a row.
    #[arg(long, default_value_t = 20)]
    pub max_bad_steps: u32,
    /// Continue the run in --out from last.safetensors.
    #[arg(long)]
    pub resume: bool,
    /// Stop (checkpoint and exit, as on Ctrl-C) after this many seconds.
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Stop (checkpoint and exit) after this step.
    #[arg(long, hide = true)]
    pub stop_after: Option<u64>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl PretrainFlowArgs {
    pub fn options(&self) -> FlowPretrainOptions {
        let mut o = FlowPretrainOptions::new(
            &self.data,
            parse_list(&self.train),
            parse_list(&self.val),
            &self.out,
        );
        o.preset = self.preset.clone();
        o.steps = self.steps;
        o.batch = self.batch;
        o.lr = self.lr;
        o.warmup_steps = self.warmup;
        o.final_lr_fraction = self.final_lr_fraction;
        o.clip_norm = self.clip_norm;
        o.seed = self.seed;
        o.mirror_probability = self.mirror;
        o.resize = self.resize;
        o.checkpoint_every = self.checkpoint_every;
        o.validate_every = self.validate_every;
        o.max_bad_steps = self.max_bad_steps;
        o.resume = self.resume;
        o.max_seconds = self.max_seconds;
        o.stop_after = self.stop_after;
        o.progress = !self.quiet;
        o
    }
}

pub fn run(args: PretrainFlowArgs) -> anyhow::Result<()> {
    let opts = args.options();
    // Options are checked before the adapter opens: a typo fails at once.
    opts.validate()?;
    let _claim = super::outputs::claim(
        &[super::outputs::folder("--out", &opts.out)],
        &[("--data", &opts.data)],
    )?;
    let gpu = Gpu::new()?;
    let out = pretrain_flow(&gpu, &opts)?;
    let first = out.losses.first().map(|l| l.1);
    let last = out.losses.last().map(|l| l.1);
    println!(
        "{} at step {}/{} ({} applied, {} skipped) in {:.1} s, {:.2} frame pairs/s; loss {} -> {}",
        if out.interrupted {
            "stopped"
        } else {
            "finished"
        },
        out.step,
        opts.steps,
        out.applied,
        out.skipped,
        out.seconds,
        out.pairs_per_second,
        first.map_or("-".into(), |l| format!("{l:.4}")),
        last.map_or("-".into(), |l| format!("{l:.4}")),
    );
    if let Some(v) = &out.last_validation {
        println!(
            "validation: EPE {:.3} px vs {:.3} px for zero flow ({} pairs, {} valid pixels)",
            v.epe, v.zero_flow_epe, v.pairs, v.pixels
        );
    }
    println!(
        "encoder: {} (uvo train --init-encoder)",
        encoder_path(&out.run_dir).display()
    );
    if let Some(signal) = uvo::train::interrupt::signal().filter(|_| out.interrupted) {
        return Err(super::exit::ExitError::interrupted(
            signal,
            format!(
                "checkpoint written at step {}; continue with --resume",
                out.step
            ),
        ));
    }
    Ok(())
}
