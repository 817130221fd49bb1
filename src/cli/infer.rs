//! `uvo infer`: poses and covariances of whole sequences (library: `uvo::infer`).

use anyhow::Context;
use std::path::PathBuf;
use uvo::data::sequences::{check_sequences, open_sequence, parse_list, sequence_frames};
use uvo::gpu::Gpu;
use uvo::infer::write::{commit_predictions, covariance_detail, provenance, stage_prediction};
use uvo::infer::Predictor;
use uvo::model::Checkpoint;

#[derive(clap::Args)]
pub struct InferArgs {
    #[arg(long)]
    pub checkpoint: PathBuf,
    #[arg(long)]
    pub data: PathBuf,
    /// Sequences, comma separated.
    #[arg(long)]
    pub sequences: String,
    /// Output folder: NN.txt, NN_cov.txt, NN_global_cov.txt.
    #[arg(long)]
    pub out: PathBuf,
    /// Monte Carlo dropout samples (0: off; needs a config with dropout).
    #[arg(long, default_value_t = 0)]
    pub mc_dropout: usize,
    /// Reset the LSTM state every N steps (default: carried over the whole sequence).
    #[arg(long)]
    pub restart_every: Option<usize>,
    /// Steps per network call.
    #[arg(long, default_value_t = 32)]
    pub chunk: usize,
    /// Scale images of another size to the network's input size.
    #[arg(long)]
    pub resize: bool,
    /// The network's own covariances, without the checkpoint's recalibration (`uvo recalibrate`).
    #[arg(long)]
    pub no_recalibration: bool,
}

pub fn run(args: InferArgs) -> anyhow::Result<()> {
    let _claim = super::outputs::claim(
        &[super::outputs::folder("--out", &args.out)],
        &[("--checkpoint", &args.checkpoint), ("--data", &args.data)],
    )?;
    let names = parse_list(&args.sequences);
    check_sequences(&args.data, &names, "--sequences")?;
    let ck = Checkpoint::load(&args.checkpoint)
        .with_context(|| format!("--checkpoint {}", args.checkpoint.display()))?;
    let mut written_by = provenance(&args.checkpoint)?;
    let cfg = ck.params.config.clone();
    let seqs = names
        .iter()
        .map(|n| open_sequence(&args.data, n, &cfg, args.resize))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let gpu = Gpu::new()?;
    let mut predictor =
        Predictor::new(&gpu, &cfg, args.chunk, args.restart_every, args.mc_dropout)?;
    predictor.set_parameters(&ck.params)?;
    if !args.no_recalibration {
        predictor.set_recalibration(ck.recalibration.clone());
        if let (Some(d), Some(c)) = (
            written_by.as_object_mut(),
            covariance_detail(ck.recalibration.as_ref()).as_object(),
        ) {
            d.extend(c.clone());
        }
    }
    uvo::files::remove_stale_temporaries(&args.out);
    // Every sequence staged before any replaces an earlier file: an
    // unreadable frame of the last one leaves the folder as it was.
    let mut staged = Vec::new();
    for (name, seq) in names.iter().zip(&seqs) {
        let frames = sequence_frames(seq, &cfg).with_context(|| format!("sequence {name}"))?;
        let pred = predictor
            .predict(&frames)
            .with_context(|| format!("sequence {name}"))?;
        staged.push((frames.frames, stage_prediction(&args.out, name, &pred)?));
    }
    let report: Vec<(String, usize, std::path::PathBuf)> = names
        .iter()
        .zip(&staged)
        .map(|(n, (f, s))| (n.clone(), *f, s.paths()[0].clone()))
        .collect();
    commit_predictions(
        &args.out,
        staged.into_iter().map(|(_, s)| s).collect(),
        &written_by,
    )?;
    for (name, frames, poses) in report {
        println!("{name}: {frames} frames -> {}", poses.display());
    }
    Ok(())
}
