//! `uvo refresh-bn`: estimates a model's batch-norm running statistics again
//! for its own weights over fixed training batches (what `uvo train
//! --bn-refresh-batches` does before each validation), and with `--val`
//! scores the model before and after on held-out sequences.

use anyhow::{bail, Context};
use std::path::PathBuf;
use uvo::data::cache::CachePolicy;
use uvo::data::kitti::Camera;
use uvo::data::sampler::{SamplerConfig, WindowSource};
use uvo::data::sequences::{check_sequences, parse_list};
use uvo::gpu::Gpu;
use uvo::model::network::{Network, NetworkOptions};
use uvo::model::Checkpoint;
use uvo::train::batch_norm_refresh::BatchNormRefresh;
use uvo::train::options::check_probability;
use uvo::train::validation::{
    load_sequences, training_mean_step, validate, validation_predictor, ValidationResult,
};

#[derive(clap::Args)]
pub struct RefreshBnArgs {
    /// The model (a `uvo train` checkpoint or a model file) with batch norm.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// KITTI-format root holding the training sequences.
    #[arg(long)]
    pub data: PathBuf,
    /// Training sequences the batches are drawn from, comma separated.
    #[arg(long)]
    pub train: String,
    /// Held-out sequences to score the model on before and after, comma
    /// separated (KITTI t_rel / r_rel and their ratios to the mean-motion
    /// baseline of the training sequences).
    #[arg(long)]
    pub val: Option<String>,
    /// The model with the estimated statistics (no optimizer state).
    #[arg(long)]
    pub out: PathBuf,
    /// Batches the statistics are averaged over.
    #[arg(long, default_value_t = 32)]
    pub batches: usize,
    /// Windows per batch and steps per window (as the model was trained).
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    #[arg(long, default_value_t = 8)]
    pub seq_len: usize,
    /// Probability of mirroring a window left-right (as in training).
    #[arg(long = "mirror", default_value_t = 0.5)]
    pub mirror_probability: f64,
    /// The draw of the batches (`uvo train` uses the run's `--seed`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Scale images of another size to the network's input size.
    #[arg(long)]
    pub resize: bool,
}

pub fn run(args: RefreshBnArgs) -> anyhow::Result<()> {
    let _claim = super::outputs::claim(
        &[super::outputs::file("--out", &args.out)],
        &[("--checkpoint", &args.checkpoint), ("--data", &args.data)],
    )?;
    if args.batches == 0 || args.batch == 0 || args.seq_len == 0 {
        bail!("--batches, --batch and --seq-len must be at least 1");
    }
    check_probability("--mirror", args.mirror_probability)?;
    let train = parse_list(&args.train);
    check_sequences(&args.data, &train, "--train")?;
    let val = args.val.as_deref().map(parse_list).unwrap_or_default();
    check_sequences(&args.data, &val, "--val")?;
    let ck = Checkpoint::load(&args.checkpoint)
        .with_context(|| format!("--checkpoint {}", args.checkpoint.display()))?;
    let cfg = ck.params.config.clone();
    if !cfg.batch_norm {
        bail!(
            "--checkpoint {}: the network has no batch norm",
            args.checkpoint.display()
        );
    }
    let source = WindowSource::load(
        &args.data,
        &train,
        Camera::LeftColour,
        cfg.image_width as u32,
        cfg.image_height as u32,
        &CachePolicy::Off,
        SamplerConfig {
            seq_len: args.seq_len,
            batch: args.batch,
            seed: args.seed,
            mirror_probability: args.mirror_probability,
            ..SamplerConfig::default()
        },
    )
    .context("--train")?;
    let gpu = Gpu::new()?;
    let refresh = BatchNormRefresh::draw(&source, args.batches, args.seed)?;
    drop(source);
    let network = Network::new(
        &gpu,
        &cfg,
        args.batch,
        args.seq_len,
        NetworkOptions {
            backward: true,
            ..NetworkOptions::default()
        },
    )?;
    network.set_parameters(&ck.params)?;
    let refreshed = refresh.refreshed(&network, ck.params.clone())?;
    drop(network);
    if !val.is_empty() {
        let sequences = load_sequences(&args.data, &val, &cfg, args.resize, "--val")?;
        let mean_step = training_mean_step(&args.data, &train)?;
        let mut predictor = validation_predictor(&gpu, &cfg)?;
        let before = validate(&mut predictor, &ck.params, &sequences, Some(&mean_step))?;
        let after = validate(&mut predictor, &refreshed, &sequences, Some(&mean_step))?;
        println!("on {}:", val.join(","));
        for (what, v) in [("before", &before), ("after", &after)] {
            println!("  {what:<6} {}", summary(v));
        }
        println!(
            "  json {}",
            serde_json::json!({ "before": before, "after": after })
        );
    }
    Checkpoint {
        params: refreshed,
        optimizer: None,
        recalibration: ck.recalibration,
    }
    .save(&args.out)?;
    println!(
        "batch-norm statistics over {} batches of {} x {} pairs: {}",
        refresh.batches(),
        args.batch,
        args.seq_len,
        args.out.display()
    );
    Ok(())
}

fn summary(v: &ValidationResult) -> String {
    let f = |x: Option<f64>| x.map_or("-".to_string(), |x| format!("{x:.2}"));
    format!(
        "t_rel {} % ({}x baseline), r_rel {} deg/100 m ({}x), forward step correlation {}",
        f(v.t_rel_pct),
        f(v.t_ratio),
        f(v.r_deg_per_100m),
        f(v.r_ratio),
        f(v.step_correlation[2])
    )
}
