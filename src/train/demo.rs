//! `uvo demo`, the main job: a fresh synthetic world from the seed, the
//! bundled model (or, without it, a model trained here) and the mean-motion
//! baseline evaluated on its held-out sequences, a short training run to
//! show the loss falling, then `report.md` and `summary.json`.
//!
//! The world is rendered at twice the network's input size and read
//! downscaled, as the bundled model's training world is (the downscaling
//! averages 2x2 rays per pixel). Every sequence is 600 frames: the held-out
//! ones give tens of KITTI segments each, and the training ones give the
//! baseline its mean step, which shorter sequences would bias low (a
//! procedural drive starts slowly).

use super::options::TrainOptions;
use super::trainer::{best_checkpoint_path, last_checkpoint_path, train, TrainOutcome};
use crate::data::sequences::{open_sequence, sequence_frames};
use crate::data::synth::{self, SynthConfig};
use crate::eval::ate::Alignment;
use crate::eval::run::{run_eval, EvalOptions};
use crate::files::write_atomic;
use crate::gpu::Gpu;
use crate::infer::baseline::{constant_motion_trajectory, mean_relative_pose};
use crate::infer::write::write_prediction;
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
    // Small steps, so that a couple of minutes on a software GPU are tens of steps.
    opts.batch = 2;
    opts.seq_len = 6;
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
        write_prediction(&pred_dir, name, &pred)?;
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
