//! `uvo reproduce`: the paper's three experiments in one command, on a
//! synthetic world generated for the purpose or on KITTI. Table I (the four
//! losses on held-out sequences, over seeds, with the mean-motion baseline),
//! Table II (calibration of the `uvo` intervals against a fixed interval
//! fitted on validation), Table III (loop closure with fixed or network
//! covariances) and the weighting figure, written to `DIR/REPRODUCTION.md`
//! and `DIR/reproduction.json`. Finished training runs in `DIR` are reused,
//! so an interrupted reproduction continues where it stopped.

pub mod data;
pub mod plan;
pub mod predictions;
pub mod report;
pub mod runs;
pub mod stats;
pub mod table_calibration;
pub mod table_loopclose;
pub mod table_odometry;
pub mod weighting_figure;

use crate::files::write_atomic;
use crate::gpu::Gpu;
use anyhow::{bail, Context, Result};
use plan::{Scale, ScalePlan};
use predictions::{load_sequences, predict_model, ModelPredictions};
use report::{Reproduction, Timing};
use runs::{train_options, train_or_reuse, TrainedModel, LOSSES};
use std::path::PathBuf;
use std::time::Instant;

pub struct ReproduceOptions {
    pub out: PathBuf,
    /// The flow-pretrained encoder of scales that start from one (default:
    /// [`DEFAULT_ENCODER`]).
    pub encoder: Option<PathBuf>,
    pub kitti: Option<PathBuf>,
    pub scale: Scale,
    pub seeds: usize,
    /// The command line as typed, for the report.
    pub command_line: String,
}

pub struct ReproduceOutcome {
    pub report: PathBuf,
    pub json: PathBuf,
    pub wall_seconds: f64,
}

/// The preset string the trainer takes: a preset's name, or the network
/// written to `DIR/network.toml` (rewritten only when it changed, so that
/// earlier runs' recorded options still match).
fn preset_for(plan: &ScalePlan, out: &std::path::Path) -> Result<String> {
    if let Some(p) = plan.preset {
        return Ok(p.to_string());
    }
    let path = out.join("network.toml");
    let text = plan.network.to_toml_string();
    if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
        write_atomic(&path, text.as_bytes())?;
    }
    Ok(path.display().to_string())
}

/// The encoder the `small` scale starts from: the one committed with the
/// project, pretrained by `uvo pretrain-flow` (runs/flow-small/config.json
/// records how; docs/LEARNING.md, "Flow pretraining").
pub const DEFAULT_ENCODER: &str = "runs/flow-small/encoder.safetensors";

/// The encoder every run of the plan starts from, checked before any work.
fn encoder_for(plan: &ScalePlan, given: Option<&std::path::Path>) -> Result<Option<PathBuf>> {
    if !plan.train.needs_encoder {
        if let Some(e) = given {
            bail!(
                "--init-encoder {}: scale {} trains from a fresh network; only --scale small starts from an encoder",
                e.display(),
                plan.scale.name()
            );
        }
        return Ok(None);
    }
    let path = given.map_or_else(|| PathBuf::from(DEFAULT_ENCODER), PathBuf::from);
    if !path.is_file() {
        bail!(
            "--init-encoder {}: no such file; scale {} starts every run from a flow-pretrained encoder (the project's is {DEFAULT_ENCODER}, run from the repository's root, or make one with `uvo pretrain-flow`)",
            path.display(),
            plan.scale.name()
        );
    }
    Ok(Some(std::path::absolute(&path)?))
}

pub fn reproduce(o: &ReproduceOptions) -> Result<ReproduceOutcome> {
    let started = Instant::now();
    // Read now: the tree may change while a long reproduction runs.
    let git_revision = crate::train::revision::git_revision();
    if o.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("{}: cannot create", o.out.display()))?;
    let out = std::path::absolute(&o.out)?;
    let plan = ScalePlan::new(o.scale);
    let gpu = Gpu::new()?;
    let preset = preset_for(&plan, &out)?;
    let mut timing = Timing::default();

    let t = Instant::now();
    let split = match &o.kitti {
        Some(root) => data::kitti_split(root)?,
        None => data::synthetic_split(&gpu, &out, &plan.world, &plan.network)?,
    };
    timing.data_seconds = t.elapsed().as_secs_f64();

    // Seed by seed, so that an interrupted reproduction has whole seeds.
    let t = Instant::now();
    let runs_dir = out.join("runs");
    let mut models: Vec<TrainedModel> = Vec::new();
    let encoder = encoder_for(&plan, o.encoder.as_deref())?;
    let seeds: Vec<u64> = (plan.first_seed..plan.first_seed + o.seeds as u64).collect();
    for &seed in &seeds {
        for loss in LOSSES {
            let opts = train_options(
                &split,
                &plan.train,
                &preset,
                encoder.as_deref(),
                loss,
                seed,
                &runs_dir,
            );
            models.push(train_or_reuse(&gpu, &opts)?);
        }
    }
    timing.training_seconds = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let test = load_sequences(&split.root, &split.test, &plan.network, split.resize)
        .context("test sequences")?;
    let val = load_sequences(&split.root, &split.val, &plan.network, split.resize)
        .context("validation sequences")?;
    let mut preds: Vec<ModelPredictions> = Vec::with_capacity(models.len());
    for m in &models {
        eprintln!("uvo reproduce: inference with {}", m.checkpoint.display());
        let needs_val: &[_] = if m.loss == "uvo" { &val } else { &[] };
        preds.push(predict_model(
            &gpu,
            m,
            &test,
            needs_val,
            &out.join("predictions")
                .join(format!("{}-seed{}", m.loss, m.seed)),
        )?);
    }
    timing.inference_seconds = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let figures = out.join("figures");
    let mut rows = Vec::new();
    for loss in LOSSES.map(|l| l.name()) {
        let figs = models
            .iter()
            .zip(&preds)
            .filter(|(m, _)| m.loss == loss)
            .map(|(m, p)| {
                table_odometry::score(
                    &test,
                    &p.test.iter().map(|s| s.global_poses()).collect::<Vec<_>>(),
                    &out.join("predictions")
                        .join(format!("{}-seed{}", m.loss, m.seed)),
                )
            })
            .collect::<Result<Vec<_>>>()?;
        rows.push(table_odometry::row(
            table_odometry::loss_label(loss),
            loss,
            &figs,
        ));
    }
    let train_gt = load_train_poses(&split)?;
    let base = table_odometry::baseline_figures(&train_gt, &test, &out.join("baseline"))?;
    let segments = base.sequences.iter().map(|s| s.segments).collect();
    rows.push(table_odometry::row(
        "mean-motion baseline (reference)",
        "baseline",
        std::slice::from_ref(&base),
    ));
    let table1 = table_odometry::table(split.test.clone(), segments, rows);

    let uvo: Vec<(&TrainedModel, &ModelPredictions)> = models
        .iter()
        .zip(&preds)
        .filter(|(m, _)| m.loss == "uvo")
        .collect();
    let per_seed: Vec<_> = uvo
        .iter()
        .map(|(m, p)| {
            (
                m.seed,
                table_calibration::calibrate_model(&test, &p.test, &val, &p.val),
            )
        })
        .collect();
    let table2 = table_calibration::table(&per_seed, &figures)?;

    let uvo_test: Vec<&[_]> = uvo.iter().map(|(_, p)| p.test.as_slice()).collect();
    let mse_composed_test: Vec<&[_]> = models
        .iter()
        .zip(&preds)
        .filter(|(m, _)| m.loss == "mse-composed")
        .map(|(_, p)| p.test.as_slice())
        .collect();
    let weighting = weighting_figure::weighting(
        &test,
        &uvo_test,
        &mse_composed_test,
        plan.weighting_max_steps,
        &figures,
    )?;
    timing.tables_seconds = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let checkpoint = &uvo.first().context("no uvo model")?.0.checkpoint;
    let table3 = table_loopclose::loop_table(
        &gpu,
        checkpoint,
        &split.loop_root,
        &split.loops,
        split.resize,
        &out.join("loopclose"),
    );
    timing.loopclose_seconds = t.elapsed().as_secs_f64();
    timing.wall_seconds = started.elapsed().as_secs_f64();

    let r = Reproduction {
        scale: plan.clone(),
        seeds,
        command_line: o.command_line.clone(),
        adapter: format!(
            "{} ({}, driver {} {})",
            gpu.info.name, gpu.info.backend, gpu.info.driver, gpu.info.driver_info
        ),
        git_revision,
        split,
        preset,
        models,
        table1,
        table2,
        weighting,
        table3,
        timing,
    };
    let (report, json) = report::write(&r, &out)?;
    Ok(ReproduceOutcome {
        report,
        json,
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}

fn load_train_poses(split: &data::DataSplit) -> Result<Vec<Vec<crate::lie::Pose>>> {
    split
        .train
        .iter()
        .map(|n| crate::lie::pose_file::read_poses(&crate::data::kitti::pose_path(&split.root, n)))
        .collect()
}
