//! `uvo demo`, the main job: a fresh synthetic world from the seed, the
//! bundled model (or, without it, a model trained here) and the mean-motion
//! baseline evaluated on its held-out sequences, the calibration of its
//! covariances against a constant one, a short training run (this machine's
//! training speed; with no bundled model, the model itself), then
//! `report.md` and `summary.json`.
//!
//! The world is rendered at twice the network's input size and read
//! downscaled, as the bundled model's training world is (the downscaling
//! averages 2x2 rays per pixel). Every sequence is 600 frames: the held-out
//! ones give tens of KITTI segments each, and the training ones give the
//! baseline its mean step, which shorter sequences would bias low (a
//! procedural drive starts slowly).

use super::learning_curve::{write_curve, CurveRun};
use super::options::TrainOptions;
use super::trainer::{best_checkpoint_path, last_checkpoint_path, train, TrainOutcome};
use crate::data::sequences::{open_sequence, sequence_frames};
use crate::data::synth::{self, SynthConfig};
use crate::eval::ate::Alignment;
use crate::eval::consistency::{axis_cells, window_model, Consistency, MAX_WINDOW};
use crate::eval::constant_covariance::constant_covariance_consistency;
use crate::eval::run::{run_eval, EvalOptions};
use crate::files::write_atomic;
use crate::gpu::Gpu;
use crate::infer::baseline::{constant_motion_trajectory, mean_relative_pose};
use crate::infer::write::{covariance_detail, write_prediction};
use crate::infer::Predictor;
use crate::lie::pose_file::{format_poses, read_poses};
use crate::model::{Checkpoint, NetworkConfig};
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct DemoOptions {
    pub out: PathBuf,
    pub seed: u64,
    pub from_scratch: bool,
    /// Seconds of the training run (short run, or the whole training with `from_scratch`).
    pub train_seconds: f64,
    pub model: PathBuf,
    pub train_sequences: usize,
    pub test_sequences: usize,
    /// Frames of each training sequence.
    pub frames: usize,
    /// Frames of each held-out sequence.
    pub test_frames: usize,
    /// The preset trained here when there is no bundled model (or with `from_scratch`).
    pub preset: String,
}

impl DemoOptions {
    pub fn new(out: impl Into<PathBuf>, seed: u64) -> Self {
        Self {
            out: out.into(),
            seed,
            from_scratch: false,
            train_seconds: 120.0,
            model: BUNDLED_MODEL.into(),
            train_sequences: 2,
            test_sequences: 2,
            frames: 600,
            test_frames: 600,
            preset: "small".into(),
        }
    }
}

/// The model `uvo demo` evaluates by default.
pub const BUNDLED_MODEL: &str = "models/uvo-small.safetensors";

pub struct DemoSummary {
    pub report: PathBuf,
    pub summary: PathBuf,
}

/// The world seed of a demo seed: a demo-specific hash, so no demo world
/// coincides with a world made by `uvo synth --seed N` for training.
pub fn demo_world_seed(seed: u64) -> u64 {
    let mut z = seed ^ 0x00de_4d05_eed0_0001;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn evaluate_dir(
    gt: &Path,
    est: &Path,
    cov: Option<&Path>,
    report: &Path,
) -> Result<crate::eval::run::EvalOutcome> {
    run_eval(&EvalOptions {
        gt: gt.to_path_buf(),
        est: est.to_path_buf(),
        cov: cov.map(Path::to_path_buf),
        alignment: Alignment::None,
        fixed_interval_from: None,
        plots: None,
        report: Some(report.to_path_buf()),
        ellipse_every: 100,
        independent_windows: false,
    })
}

pub fn run_demo(o: &DemoOptions) -> Result<DemoSummary> {
    // A demo folder holds its worlds in world/ and world_test/; a dataset's
    // own layout at the top means --out names someone's data, which the
    // demo's files would merge into.
    if let Some(found) = ["synth.json", "sequences", "poses"]
        .iter()
        .find(|n| o.out.join(n).exists())
    {
        bail!(
            "--out {}: holds a dataset ({found}); the demo writes its worlds, runs and report into --out: choose a new folder or an earlier demo's",
            o.out.display()
        );
    }
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("{}: cannot create", o.out.display()))?;
    let out = std::path::absolute(&o.out)?;
    let gpu = Gpu::new()?;
    let bundled = o.model.is_file() && !o.from_scratch;
    let cfg = if bundled {
        Checkpoint::load(&o.model)?.params.config
    } else {
        NetworkConfig::from_preset_or_file(&o.preset)?
    };
    let mut notes: Vec<String> = Vec::new();

    // 1. The world: short training sequences and long held-out ones, each
    // set from its own seed (so neither is a prefix of the other).
    let data = out.join("world");
    let test_data = out.join("world_test");
    let world_seed = demo_world_seed(o.seed);
    let render = |root: &Path,
                  sequences: usize,
                  frames: usize,
                  seed: u64,
                  first: usize|
     -> Result<Vec<String>> {
        let mut sc = SynthConfig::new(root);
        sc.sequences = sequences;
        sc.frames = Some(frames);
        sc.width = 2 * cfg.image_width as u32;
        sc.height = 2 * cfg.image_height as u32;
        sc.seed = seed;
        sc.first_sequence = first;
        // The demo's folder is its own: a rerun renders its worlds afresh.
        sc.overwrite = true;
        eprintln!("uvo demo: rendering {sequences} sequences of {frames} frames at {}x{} (world seed {seed}) into {}", sc.width, sc.height, root.display());
        Ok(synth::generate(&gpu, &sc, |_| {})?.sequences)
    };
    let t = Instant::now();
    let train_names = render(&data, o.train_sequences, o.frames, world_seed, 0)?;
    let test_names = render(
        &test_data,
        o.test_sequences,
        o.test_frames,
        world_seed.wrapping_add(1),
        o.train_sequences,
    )?;
    let render_s = t.elapsed().as_secs_f64();
    let (render_w, render_h) = (2 * cfg.image_width, 2 * cfg.image_height);

    // 2. The model: bundled, or trained here.
    // No validation: the held-out sequences stay out of every choice made in training.
    let mut opts = TrainOptions::new(&data, train_names.clone(), vec![], out.join("train_run"));
    // The short run trains the evaluated model's network from scratch.
    let network_toml = out.join("network.toml");
    write_atomic(&network_toml, cfg.to_toml_string().as_bytes())?;
    opts.preset = network_toml.display().to_string();
    opts.resize = true;
    // With the bundled model the run measures this machine's training speed
    // at the shape the bundled model was trained with (8 x 8 frame pairs);
    // a model trained here takes small steps, so that a couple of minutes on
    // a software GPU are tens of updates.
    (opts.batch, opts.seq_len) = if bundled { (8, 8) } else { (2, 6) };
    opts.lr = 1e-3;
    opts.steps = Some(1_000_000);
    opts.warmup_steps = 5;
    opts.max_seconds = Some(o.train_seconds);
    opts.checkpoint_every = 25;
    opts.validate_every = 0;
    opts.progress = true;
    opts.seed = o.seed;
    let _ = std::fs::remove_dir_all(&opts.out); // a previous demo's run: this one starts afresh
    eprintln!(
        "uvo demo: training the {}x{} network for up to {:.0} s ({} steps of {}x{} frame pairs at most)",
        cfg.image_width,
        cfg.image_height,
        o.train_seconds,
        opts.steps.unwrap_or(0),
        opts.batch,
        opts.seq_len
    );
    let run: TrainOutcome = train(&gpu, &opts)?;
    let (model_path, model_kind) = if bundled {
        (
            o.model.clone(),
            format!("bundled model {}", o.model.display()),
        )
    } else {
        let note = if o.from_scratch {
            format!(
                "--from-scratch: the model was trained here for {:.0} s ({} steps)",
                run.seconds, run.step
            )
        } else {
            format!(
                "THE BUNDLED MODEL {} IS MISSING: the model evaluated below is the one trained here for only {:.0} s ({} steps, {} frame pairs), not the pretrained model, so its figures say nothing about what the network can do when trained",
                o.model.display(),
                run.seconds,
                run.step,
                run.step as usize * opts.batch * opts.seq_len
            )
        };
        eprintln!("uvo demo: {note}");
        notes.push(note);
        let best = best_checkpoint_path(&run.run_dir);
        (
            if best.is_file() {
                best
            } else {
                last_checkpoint_path(&run.run_dir)
            },
            "model trained by this demo".to_string(),
        )
    };

    // 3. Inference and baseline on the held-out sequences.
    let ck = Checkpoint::load(&model_path)?;
    let mcfg = ck.params.config.clone();
    if mcfg != cfg {
        anyhow::bail!(
            "{}: the evaluated model's network differs from the one the world was rendered for",
            model_path.display()
        );
    }
    let mut predictor = Predictor::new(&gpu, &mcfg, 32, None, 0)?;
    predictor.set_parameters(&ck.params)?;
    predictor.set_recalibration(ck.recalibration.clone());
    let recorded = covariance_detail(ck.recalibration.as_ref());
    let pred_dir = out.join("predictions");
    let base_dir = out.join("baseline");
    let gt_dir = out.join("gt");
    let train_traj: Vec<_> = train_names
        .iter()
        .map(|n| read_poses(&crate::data::kitti::pose_path(&data, n)))
        .collect::<Result<_>>()?;
    let mean_step = mean_relative_pose(&train_traj)?;
    std::fs::create_dir_all(&base_dir)?;
    std::fs::create_dir_all(&gt_dir)?;
    for name in &test_names {
        let seq = open_sequence(&test_data, name, &mcfg, true)?;
        let pred = predictor.predict(&sequence_frames(&seq, &mcfg)?)?;
        write_prediction(&pred_dir, name, &pred, &recorded)?;
        let gt = seq.poses_required()?;
        write_atomic(
            &gt_dir.join(format!("{name}.txt")),
            format_poses(gt).as_bytes(),
        )?;
        write_atomic(
            &base_dir.join(format!("{name}.txt")),
            format_poses(&constant_motion_trajectory(&mean_step, gt.len())).as_bytes(),
        )?;
    }
    // The same model on the demo's training sequences, which the bundled
    // model never saw: the constant covariance its steps' errors fit is the
    // fixed interval its covariances must beat on the held-out steps.
    let mut track =
        |root: &Path, name: &str| -> Result<(Vec<crate::lie::Pose>, Vec<crate::lie::Pose>)> {
            let seq = open_sequence(root, name, &mcfg, true)?;
            let pred = predictor.predict(&sequence_frames(&seq, &mcfg)?)?;
            Ok((seq.poses_required()?.to_vec(), pred.global_poses()))
        };
    let fit_tracks = train_names
        .iter()
        .map(|n| track(&data, n))
        .collect::<Result<Vec<_>>>()?;
    let test_tracks = test_names
        .iter()
        .map(|n| {
            Ok((
                read_poses(&gt_dir.join(format!("{n}.txt")))?,
                read_poses(&pred_dir.join(format!("{n}.txt")))?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let constant = constant_covariance_consistency(&fit_tracks, &test_tracks, MAX_WINDOW);
    let model_report = out.join("model_eval").join("report.md");
    let model_eval = evaluate_dir(&gt_dir, &pred_dir, Some(&pred_dir), &model_report)?;
    let base_eval = evaluate_dir(
        &gt_dir,
        &base_dir,
        None,
        &out.join("baseline_eval").join("report.md"),
    )?;
    let (m, b) = (
        &model_eval.evaluation.figures.pooled,
        &base_eval.evaluation.figures.pooled,
    );

    // 4. Report and summary.
    let ratio = |x: f64, y: f64| {
        if y > 0.0 {
            format!("{:.2}x", x / y)
        } else {
            "-".into()
        }
    };
    let mut r = String::new();
    writeln!(r, "# uvo demo\n")?;
    writeln!(
        r,
        "World: `{}` and `{}` (demo seed {}, world seeds {} and {}), {} training sequences ({}) of {} frames, {} held-out test sequences ({}) of {} frames, rendered at {}x{} and read at the network's {}x{}; rendered in {:.1} s.\n",
        data.display(),
        test_data.display(),
        o.seed,
        world_seed,
        world_seed.wrapping_add(1),
        train_names.len(),
        train_names.join(", "),
        o.frames,
        test_names.len(),
        test_names.join(", "),
        o.test_frames,
        render_w,
        render_h,
        cfg.image_width,
        cfg.image_height,
        render_s
    )?;
    for n in &notes {
        writeln!(r, "**Note:** {n}\n")?;
    }
    writeln!(
        r,
        "## Held-out sequences (KITTI metric, pooled over all segments)\n"
    )?;
    writeln!(
        r,
        "| predictor | segments | t_rel (%) | r_rel (deg/100 m) |\n| --- | --- | --- | --- |"
    )?;
    writeln!(
        r,
        "| {model_kind} (`{}`) | {} | {:.3} | {:.3} |",
        model_path.display(),
        m.segments,
        m.t_rel_pct,
        m.r_deg_per_100m
    )?;
    writeln!(
        r,
        "| mean-motion baseline | {} | {:.3} | {:.3} |",
        b.segments, b.t_rel_pct, b.r_deg_per_100m
    )?;
    writeln!(
        r,
        "| model / baseline | | {} | {} |\n",
        ratio(m.t_rel_pct, b.t_rel_pct),
        ratio(m.r_deg_per_100m, b.r_deg_per_100m)
    )?;
    writeln!(r, "The baseline predicts every step as the mean relative pose of the training sequences' ground truth. Target: the model at most 0.5x the baseline on both.\n")?;
    writeln!(r, "Full evaluations with plots: [model](model_eval/report.md), [baseline](baseline_eval/report.md).\n")?;
    for f in model_eval
        .written
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
    {
        if let Ok(rel) = f.strip_prefix(&out) {
            writeln!(r, "![{}]({})\n", rel.display(), rel.display())?;
        }
    }
    let windows = model_eval
        .evaluation
        .figures
        .consistency
        .clone()
        .unwrap_or_default();
    uncertainty_section(
        &mut r,
        &windows,
        &model_eval.evaluation.figures.window_lag_correlation,
        constant.as_ref().map(|c| c.1.as_slice()),
        bundled,
    )?;
    if bundled {
        training_speed_section(&mut r, &out, &run, &opts, &gpu.info.name)?;
    } else {
        writeln!(r, "## Training here\n")?;
        writeln!(r, "The evaluated model's network ({}x{}) from scratch, batch {} x {} steps, Adam lr {} with {} warm-up steps, loss {}: {} steps in {:.1} s ({:.2} frame pairs/s) on {} ({:?}).\n", cfg.image_width, cfg.image_height, opts.batch, opts.seq_len, opts.lr, opts.warmup_steps, opts.loss, run.step, run.seconds, run.frames_per_second, gpu.info.name, gpu.info.backend)?;
        writeln!(
            r,
            "| step | loss (mean of the steps up to it since the previous row) |\n| --- | --- |"
        )?;
        for (step, l) in loss_table(&run.losses, 12) {
            writeln!(r, "| {step} | {l:.4} |")?;
        }
        writeln!(
            r,
            "\nPer-step log: `{}`.",
            run.run_dir.join("metrics.jsonl").display()
        )?;
    }
    let report = out.join("report.md");
    write_atomic(&report, r.as_bytes())?;
    let summary = json!({
        "data": data,
        "train": train_names,
        "test": test_names,
        "test_data": test_data,
        "model_path": model_path,
        "bundled": bundled,
        "predictions": pred_dir,
        "model": { "t_rel_pct": m.t_rel_pct, "r_deg_per_100m": m.r_deg_per_100m, "segments": m.segments },
        "baseline": { "t_rel_pct": b.t_rel_pct, "r_deg_per_100m": b.r_deg_per_100m, "segments": b.segments },
        "ratio": { "t_rel": m.t_rel_pct / b.t_rel_pct, "r_rel": m.r_deg_per_100m / b.r_deg_per_100m },
        "consistency": windows,
        "constant_covariance": constant.as_ref().map(|(sigma, c)| json!({
            "fitted_on": train_names,
            "variances": (0..6).map(|a| sigma[(a, a)]).collect::<Vec<f64>>(),
            "consistency": c,
        })),
        "training_speed": { "steps": run.step, "seconds": run.seconds, "frame_pairs_per_s": run.frames_per_second, "batch": opts.batch, "seq_len": opts.seq_len },
    });
    let summary_path = out.join("summary.json");
    write_atomic(
        &summary_path,
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok(DemoSummary {
        report,
        summary: summary_path,
    })
}

/// The committed runs that made the bundled model (models/README.md), each
/// with the frame pairs seen before its first step: flow pretraining's 32 000.
/// The bundled model is the first reproduction recipe's uvo-loss run of seed
/// 3 (its first 800 steps the standardised squared error), recalibrated on
/// validation; `models/uvo-small-run` keeps that run's record, which the
/// reproduction's own records may replace.
const BUNDLED_MODEL_RUNS: [(&str, &str, f64); 1] = [(
    "the reproduction's uvo run, seed 3: the means for 800 steps, then the uvo loss",
    "models/uvo-small-run",
    32_000.0,
)];

/// Frame pairs of the bundled model's training after flow pretraining (to
/// its best step, 1 600 steps of 8 x 8), for the time it would take here.
const BUNDLED_MODEL_PAIRS: f64 = 102_400.0;

/// The calibration at a glance: coverage, NEES and NLL of the held-out steps
/// and windows (the full tables and the calibration curve are in the model's
/// evaluation), beside a constant covariance fitted on the training sequences.
fn uncertainty_section(
    r: &mut String,
    windows: &[Consistency],
    lag_correlation: &[[f64; 6]],
    constant: Option<&[Consistency]>,
    bundled: bool,
) -> Result<()> {
    writeln!(r, "## Uncertainty on the held-out steps\n")?;
    let Some(step) = windows.first() else {
        writeln!(r, "No step covariances to score.\n")?;
        return Ok(());
    };
    writeln!(r, "Whether the predicted covariances hold the errors as a Gaussian would: a calibrated model puts 68.3 / 95.4 / 99.7 % of the errors within 1 / 2 / 3 sigma on every axis, has a mean z^2 of 1 and a mean 6-D NEES of 6, and its sigma follows the error (Spearman correlation of sigma with the error's size above 0). Single steps:\n")?;
    writeln!(
        r,
        "| axis | within 1 / 2 / 3 sigma | mean z^2 | median sigma | Spearman(sigma, abs e) |\n| --- | --- | --- | --- | --- |"
    )?;
    for a in &step.axes {
        writeln!(r, "| {} | {} |", a.axis, axis_cells(a))?;
    }
    let fitted_on = if bundled {
        "the demo's training sequences, which the model never saw"
    } else {
        "the demo's training sequences (the ones this model was trained on)"
    };
    writeln!(r, "\nOver windows of k steps (the step covariances compounded to 4th order {} against the composed motion), with the Gaussian NLL of a constant covariance fitted on {fitted_on} (its steps as independent); lower NLL is better:\n", window_model(lag_correlation))?;
    writeln!(
        r,
        "| window (steps) | NEES 6-D mean (ideal 6) | in chi2(6) 95 % band | NLL, network (nats) | NLL, constant covariance |\n| --- | --- | --- | --- | --- |"
    )?;
    for w in windows {
        let fixed = constant
            .and_then(|c| c.iter().find(|c| c.window == w.window))
            .map_or("-".to_string(), |c| format!("{:.2}", c.gaussian_nll));
        writeln!(
            r,
            "| {} | {:.2} | {:.1} % | {:.2} | {fixed} |",
            w.window, w.nees_6d.mean, w.nees_6d.inside_band_pct, w.gaussian_nll
        )?;
    }
    writeln!(
        r,
        "\nEvery figure per window and axis, and the calibration curve: [model evaluation](model_eval/report.md).\n"
    )?;
    Ok(())
}

/// With the bundled model, the short run measures training speed here; how
/// the bundled model learned is shown from its committed runs.
fn training_speed_section(
    r: &mut String,
    out: &Path,
    run: &TrainOutcome,
    opts: &TrainOptions,
    adapter: &str,
) -> Result<()> {
    writeln!(r, "## Training on this machine\n")?;
    writeln!(r, "`uvo train` on the bundled model's network at the batch it was trained with ({} x {} frame pairs): {} steps in {:.1} s, {:.1} frame pairs/s on {adapter}. At that speed the bundled model's training after flow pretraining ({:.0} frame pairs) takes about {:.1} h here. A run this short is a speed check, not a lesson: learning the forward speed takes tens of thousands of pairs (docs/LEARNING.md). Per-step log: `{}`.\n", opts.batch, opts.seq_len, run.step, run.seconds, run.frames_per_second, BUNDLED_MODEL_PAIRS, if run.frames_per_second > 0.0 { BUNDLED_MODEL_PAIRS / run.frames_per_second / 3600.0 } else { f64::NAN }, run.run_dir.join("metrics.jsonl").display())?;
    let runs: Vec<CurveRun> = BUNDLED_MODEL_RUNS
        .iter()
        .map(|(label, dir, offset)| CurveRun {
            label: label.to_string(),
            dir: PathBuf::from(dir),
            offset_pairs: *offset,
        })
        .filter(|c| c.dir.join("metrics.jsonl").is_file())
        .collect();
    if runs.len() < BUNDLED_MODEL_RUNS.len() {
        writeln!(r, "How the bundled model learned: its runs' logs ({}) are not here (run `uvo demo` from the repository's root); see docs/learning/learning-curve.png.\n", BUNDLED_MODEL_RUNS.map(|x| x.1).join(", "))?;
        return Ok(());
    }
    let written = write_curve(&runs, &out.join("figures"), "bundled-model-learning")?;
    writeln!(r, "How the bundled model learned (its committed runs' validation, held-out t_rel and r_rel over the mean-motion baseline's against frame pairs seen):\n")?;
    for f in written
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
    {
        if let Ok(rel) = f.strip_prefix(out) {
            writeln!(r, "![{}]({})\n", rel.display(), rel.display())?;
        }
    }
    Ok(())
}

/// About `rows` rows: the mean loss of consecutive blocks of steps.
pub fn loss_table(losses: &[(u64, f32)], rows: usize) -> Vec<(u64, f64)> {
    if losses.is_empty() {
        return vec![];
    }
    let block = losses.len().div_ceil(rows.max(1));
    losses
        .chunks(block)
        .map(|c| {
            (
                c.last().expect("non-empty").0,
                c.iter().map(|x| x.1 as f64).sum::<f64>() / c.len() as f64,
            )
        })
        .collect()
}
