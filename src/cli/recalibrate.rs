//! `uvo recalibrate`: fits the per-axis scale of a model's covariances on
//! held-out sequences (`model::recalibration`) and writes the model again
//! with it in the metadata, where every reader applies it.

use anyhow::Context;
use std::path::PathBuf;
use uvo::data::sequences::{check_sequences, open_sequence, parse_list, sequence_frames};
use uvo::eval::calibration::step_residuals;
use uvo::eval::consistency::{consistency, consistency_by_window, Track, MAX_WINDOW};
use uvo::gpu::Gpu;
use uvo::infer::Predictor;
use uvo::model::recalibration::Recalibration;
use uvo::model::Checkpoint;

#[derive(clap::Args)]
pub struct RecalibrateArgs {
    /// The model (a `uvo train` checkpoint or a model file).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// KITTI-format root holding the held-out sequences (with ground truth).
    #[arg(long)]
    pub data: PathBuf,
    /// Held-out sequences the scale is fitted on, comma separated (never
    /// the ones the model will be scored on).
    #[arg(long)]
    pub sequences: String,
    /// The recalibrated model (parameters and the recalibration; no optimizer state).
    #[arg(long)]
    pub out: PathBuf,
    /// Scale images of another size to the network's input size.
    #[arg(long)]
    pub resize: bool,
    /// Also fit the correlation of the errors in time at lags 1..=N, with
    /// which windows of up to N + 1 steps are compounded (0: the steps
    /// taken as independent).
    #[arg(long, default_value_t = MAX_WINDOW - 1)]
    pub lags: usize,
}

pub fn run(args: RecalibrateArgs) -> anyhow::Result<()> {
    let _claim = super::outputs::claim(
        &[super::outputs::file("--out", &args.out)],
        &[("--checkpoint", &args.checkpoint), ("--data", &args.data)],
    )?;
    let names = parse_list(&args.sequences);
    check_sequences(&args.data, &names, "--sequences")?;
    let ck = Checkpoint::load(&args.checkpoint)
        .with_context(|| format!("--checkpoint {}", args.checkpoint.display()))?;
    let cfg = ck.params.config.clone();
    let gpu = Gpu::new()?;
    let mut predictor = Predictor::new(&gpu, &cfg, 32, None, 0)?;
    predictor.set_parameters(&ck.params)?;
    let mut sequences = Vec::new();
    for name in &names {
        let seq = open_sequence(&args.data, name, &cfg, args.resize)?;
        let gt = seq
            .poses_required()
            .with_context(|| format!("--sequences {name}"))?
            .to_vec();
        let pred = predictor
            .predict(&sequence_frames(&seq, &cfg)?)
            .with_context(|| format!("sequence {name}"))?;
        let est = pred.global_poses();
        let e = step_residuals(&gt, &est);
        let covs: Vec<_> = pred.step_covariances().into_iter().take(e.len()).collect();
        sequences.push((gt, est, e, covs));
    }
    let errors: Vec<_> = sequences
        .iter()
        .flat_map(|(_, _, e, _)| e.iter().copied())
        .collect();
    let covariances: Vec<_> = sequences
        .iter()
        .flat_map(|(_, _, _, c)| c.iter().copied())
        .collect();
    let before = consistency(&errors, &covariances, 1);
    let fitted_on = format!("{} sequences {}", args.data.display(), names.join(","));
    let mut r = Recalibration::fit(&errors, &covariances, fitted_on)
        .with_context(|| format!("--checkpoint {}", args.checkpoint.display()))?;
    let per_sequence: Vec<_> = sequences
        .iter()
        .map(|(_, _, e, c)| (e.as_slice(), c.as_slice()))
        .collect();
    r.fit_lag_correlation(&per_sequence, args.lags)
        .with_context(|| format!("--checkpoint {}", args.checkpoint.display()))?;
    let after: Vec<_> = covariances.iter().map(|c| r.apply(c)).collect();
    let after = consistency(&errors, &after, 1);
    if let Some(old) = &ck.recalibration {
        println!(
            "replacing the checkpoint's recalibration (fitted on {}): the fit is to the network's own covariances",
            old.fitted_on
        );
    }
    let out = Checkpoint {
        params: ck.params,
        optimizer: None,
        recalibration: Some(r.clone()),
    };
    out.save(&args.out)?;
    println!("fitted on {} steps of {}", r.steps, names.join(", "));
    println!("axis    sigma x   mean z^2 before -> after   within 1 sigma before -> after");
    for (a, axis) in uvo::eval::calibration::AXIS_NAMES.iter().enumerate() {
        println!(
            "{axis:<6} {:>8.3}   {:>8.2} -> {:<8.2}        {:>5.1} % -> {:.1} %",
            r.sigma_scale[a],
            before.axes[a].mean_z2,
            after.axes[a].mean_z2,
            before.axes[a].coverage_pct[0],
            after.axes[a].coverage_pct[0]
        );
    }
    println!(
        "NEES 6-D {:.2} -> {:.2} (ideal 6); NLL {:.2} -> {:.2} nats per step",
        before.nees_6d.mean, after.nees_6d.mean, before.gaussian_nll, after.gaussian_nll
    );
    if !r.lag_correlation.is_empty() {
        println!("lag correlation of the errors (rho_x rho_y rho_z phi_x phi_y phi_z):");
        for (d, lag) in r.lag_correlation.iter().enumerate() {
            let cells: Vec<String> = lag.iter().map(|x| format!("{x:>6.3}")).collect();
            println!("  lag {}: {}", d + 1, cells.join(" "));
        }
        let scaled: Vec<Vec<_>> = sequences
            .iter()
            .map(|(_, _, _, c)| c.iter().map(|s| r.apply(s)).collect())
            .collect();
        let tracks: Vec<Track> = sequences
            .iter()
            .zip(&scaled)
            .map(|((gt, est, _, _), c)| (gt.as_slice(), est.as_slice(), c.as_slice()))
            .collect();
        let windows = r.lag_correlation.len() + 1;
        let independent = consistency_by_window(&tracks, windows, &[]);
        let correlated = consistency_by_window(&tracks, windows, &r.lag_correlation);
        println!("window  NEES 6-D as independent -> with the lags (ideal 6)");
        for (a, b) in independent.iter().zip(&correlated).skip(1) {
            println!(
                "{:>6}  {:>8.2} -> {:.2}",
                a.window, a.nees_6d.mean, b.nees_6d.mean
            );
        }
    }
    println!("recalibrated model: {}", args.out.display());
    Ok(())
}
