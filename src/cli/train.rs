//! `uvo train`: headless batch training (library: `uvo::train`).

use std::path::PathBuf;
use uvo::data::sequences::parse_list;
use uvo::gpu::Gpu;
use uvo::train::{train, TrainOptions};

#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct TrainArgs {
    /// KITTI-format dataset root (sequences/NN/image_2, poses/NN.txt).
    #[arg(long)]
    pub data: PathBuf,
    /// Training sequences, comma separated (e.g. 00,01,02).
    #[arg(long)]
    pub train: String,
    /// Validation sequences, comma separated (empty: no validation, no best.safetensors).
    #[arg(long, default_value = "")]
    pub val: String,
    /// Network preset (tiny, small, paper, micro) or a TOML file.
    #[arg(long, default_value = "tiny")]
    pub preset: String,
    /// uvo, mse, nll or mse-composed.
    #[arg(long, default_value = "uvo")]
    pub loss: String,
    /// Per-axis weights of the squared losses: deepvo (rotation x100) or
    /// standardised (each axis by the inverse variance of the training targets).
    #[arg(long, default_value = "deepvo")]
    pub axis_weights: String,
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long)]
    pub epochs: Option<f64>,
    #[arg(long, default_value_t = 16)]
    pub batch: usize,
    #[arg(long, default_value_t = 32)]
    pub seq_len: usize,
    /// Longest composed window of the uvo / mse-composed losses.
    #[arg(long, default_value_t = 5)]
    pub window: usize,
    #[arg(long, default_value_t = 3e-4)]
    pub lr: f32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// FlowNetS weights (safetensors) for the encoder.
    #[arg(long)]
    pub init_encoder: Option<PathBuf>,
    /// A trained network (checkpoint or model) to start from, with a fresh
    /// optimiser (fine-tuning, e.g. with another --loss).
    #[arg(long)]
    pub init_model: Option<PathBuf>,
    /// Run folder: config.json, metrics.jsonl, last/best checkpoints.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from last.safetensors.
    #[arg(long)]
    pub resume: bool,
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: u64,
    /// Validate every N steps (and at the end); 0: only at the end.
    #[arg(long, default_value_t = 500)]
    pub validate_every: u64,
    /// Global gradient-norm clip (0: off).
    #[arg(long, default_value_t = 5.0)]
    pub clip_norm: f32,
    #[arg(long, default_value_t = 100)]
    pub warmup: u32,
    /// Learning rate at the end of the cosine decay, as a fraction of --lr.
    #[arg(long, default_value_t = 0.1)]
    pub final_lr_fraction: f32,
    /// Photometric jitter strength (0: off).
    #[arg(long, default_value_t = 0.1)]
    pub jitter: f32,
    #[arg(long, default_value_t = 0.5)]
    pub mirror: f64,
    #[arg(long, default_value_t = 0.0)]
    pub reverse: f64,
    /// Stop after this many NaN/Inf steps in a row.
    #[arg(long, default_value_t = 20)]
    pub max_bad_steps: u32,
    /// Scale images of another size to the network's input size.
    #[arg(long)]
    pub resize: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Stop (checkpoint and exit, as on Ctrl-C) after this step.
    #[arg(long, hide = true)]
    pub stop_after: Option<u64>,
    /// Stop (checkpoint and exit, as on Ctrl-C) after this many seconds.
    #[arg(long)]
    pub max_seconds: Option<f64>,
}

impl TrainArgs {
    pub fn options(&self) -> TrainOptions {
        let mut o = TrainOptions::new(
            &self.data,
            parse_list(&self.train),
            parse_list(&self.val),
            &self.out,
        );
        o.preset = self.preset.clone();
        o.loss = self.loss.clone();
        o.axis_weights = self.axis_weights.clone();
        o.steps = self.steps;
        o.epochs = self.epochs;
        o.batch = self.batch;
        o.seq_len = self.seq_len;
        o.window = self.window;
        o.lr = self.lr;
        o.seed = self.seed;
        o.init_encoder = self.init_encoder.clone();
        o.init_model = self.init_model.clone();
        o.resume = self.resume;
        o.checkpoint_every = self.checkpoint_every;
        o.validate_every = self.validate_every;
        o.clip_norm = self.clip_norm;
        o.warmup_steps = self.warmup;
        o.final_lr_fraction = self.final_lr_fraction;
        o.jitter = self.jitter;
        o.mirror_probability = self.mirror;
        o.reverse_probability = self.reverse;
        o.max_bad_steps = self.max_bad_steps;
        o.resize = self.resize;
        o.progress = !self.quiet;
        o.stop_after = self.stop_after;
        o.max_seconds = self.max_seconds;
        o
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let opts = args.options();
    // Options are checked before the adapter opens: a typo fails at once.
    opts.validate()?;
    let gpu = Gpu::new()?;
    let out = train(&gpu, &opts)?;
    let first = out.losses.first().map(|l| l.1);
    let last = out.losses.last().map(|l| l.1);
    println!(
        "{} at step {}/{} ({} applied, {} skipped) in {:.1} s, {:.2} frames/s; loss {} -> {}",
        if out.interrupted {
            "stopped"
        } else {
            "finished"
        },
        out.step,
        out.total_steps,
        out.applied,
        out.skipped,
        out.seconds,
        out.frames_per_second,
        first.map_or("-".into(), |l| format!("{l:.4}")),
        last.map_or("-".into(), |l| format!("{l:.4}")),
    );
    if let Some(v) = &out.last_validation {
        match (v.t_rel_pct, v.r_deg_per_100m) {
            (Some(t), Some(r)) => {
                let ratios = match (v.t_ratio, v.r_ratio) {
                    (Some(a), Some(b)) => format!("; {a:.2}x / {b:.2}x the mean-motion baseline's"),
                    _ => String::new(),
                };
                println!(
                    "validation: t_rel {t:.2} %, r_rel {r:.2} deg/100 m ({} segments){ratios}",
                    v.segments
                )
            }
            _ => println!(
                "validation: no 100 m segment; mean step translation error {:.4} m",
                v.step_translation_error_m
            ),
        }
    }
    println!("run folder: {}", out.run_dir.display());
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
