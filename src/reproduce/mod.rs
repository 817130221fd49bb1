//! `uvo reproduce`: the paper's three experiments in one command, on a
//! synthetic world generated for the purpose or on KITTI. Table I (the four
//! losses on held-out sequences, over seeds, with the mean-motion baseline),
//! Table II (calibration of the `uvo` intervals against a fixed interval
//! fitted on validation), Table III (loop closure with fixed or network
//! covariances) and the weighting figure, written to `DIR/REPRODUCTION.md`
//! and `DIR/reproduction.json`. Finished training runs in `DIR` are reused,
//! so an interrupted reproduction continues where it stopped.

pub mod data;
pub mod paired;
pub mod plan;
pub mod predictions;
pub mod records;
pub mod report;
pub mod runs;
pub mod stats;
pub mod summary;
pub mod table_calibration;
pub mod table_consistency;
pub mod table_loopclose;
pub mod table_odometry;
pub mod weighting_figure;

use crate::files::write_atomic;
use crate::gpu::Gpu;
use anyhow::{bail, Context, Result};
use plan::{Scale, ScalePlan};
use predictions::{load_sequences, predict_model, ModelPredictions};
use report::{Reproduction, Timing};
use runs::{train_options, train_or_reuse, TrainedModel, Unfinished, LOSSES};
use std::path::PathBuf;
use std::time::Instant;

pub struct ReproduceOptions {
    pub out: PathBuf,
    /// Where the training runs live (default `OUT/runs`); elsewhere, `OUT/runs`
    /// keeps only each run's config, metrics and, for the uvo loss, best parameters.
    pub runs: Option<PathBuf>,
    /// The flow-pretrained encoder of scales that start from one (default:
    /// [`DEFAULT_ENCODER`]).
    pub encoder: Option<PathBuf>,
    pub kitti: Option<PathBuf>,
    pub scale: Scale,
    pub seeds: usize,
    /// Which parameters of each run the tables score (default: the scale's).
    pub evaluate: Option<plan::Evaluated>,
    /// Train nothing: record the finished runs and their predictions, list
    /// the others, and write the tables only when every run has finished.
    pub no_training: bool,
    /// The command line as typed, for the report.
    pub command_line: String,
}

pub enum ReproduceOutcome {
    /// Every run finished: the report and its numbers.
    Written {
        report: PathBuf,
        json: PathBuf,
        wall_seconds: f64,
    },
    /// `--no-training` with runs not finished: the finished ones recorded
    /// (config, metrics, predictions), no tables.
    Unfinished {
        recorded: Vec<String>,
        not_finished: Vec<String>,
        wall_seconds: f64,
    },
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
    let mut plan = ScalePlan::new(o.scale);
    if let Some(e) = o.evaluate {
        plan.train.evaluated = e;
    }
    if plan.train.evaluated == plan::Evaluated::FinalAverage && plan.train.ema_decay == 0.0 {
        bail!(
            "--evaluate average: scale {} keeps no weight average (its runs train without --ema-decay); use --evaluate best",
            plan.scale.name()
        );
    }
    let gpu = Gpu::new()?;
    let preset = preset_for(&plan, &out)?;
    let encoder = encoder_for(&plan, o.encoder.as_deref())?;
    let mut timing = Timing::default();

    let t = Instant::now();
    let split = match &o.kitti {
        Some(root) => data::kitti_split(root)?,
        None => data::synthetic_split(&gpu, &out, &plan.world, &plan.network)?,
    };
    timing.data_seconds = t.elapsed().as_secs_f64();

    // Seed by seed, so that an interrupted reproduction has whole seeds.
    let t = Instant::now();
    let records_dir = out.join("runs");
    let runs_dir = match &o.runs {
        Some(r) => std::path::absolute(r)?,
        None => records_dir.clone(),
    };
    let mut models: Vec<TrainedModel> = Vec::new();
    let mut not_finished: Vec<String> = Vec::new();
    let seeds: Vec<u64> = (plan.first_seed..plan.first_seed + o.seeds as u64).collect();
    let unfinished = if o.no_training {
        Unfinished::Skip
    } else {
        Unfinished::Train
    };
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
            let record = records_dir.join(format!("{loss}-seed{seed}"));
            match train_or_reuse(&gpu, &opts, &record, unfinished, plan.train.evaluated)? {
                Some(m) => models.push(m),
                None => not_finished.push(format!("{loss}-seed{seed}")),
            }
        }
    }
    timing.training_seconds = t.elapsed().as_secs_f64();
    for m in &mut models {
        m.checkpoint = records::keep_record(m, &records_dir)?;
    }

    let t = Instant::now();
    let test = load_sequences(&split.root, &split.test, &plan.network, split.resize)
        .context("test sequences")?;
    let val = load_sequences(&split.root, &split.val, &plan.network, split.resize)
        .context("validation sequences")?;
    let unseen = match &split.unseen {
        Some(u) => load_sequences(&u.root, &u.sequences, &plan.network, split.resize)
            .context("the unseen world's sequences")?,
        None => vec![],
    };
    records::copy_ground_truth(&split.root, &all_sequences(&split), &out.join("gt"))?;
    if let Some(u) = &split.unseen {
        records::copy_ground_truth(&u.root, &u.sequences, &out.join("gt-unseen"))?;
    }
    let mut preds: Vec<ModelPredictions> = Vec::with_capacity(models.len());
    for m in &models {
        match &m.checkpoint {
            Some(c) => eprintln!(
                "uvo reproduce: predictions of {} ({})",
                m.run_name(),
                c.display()
            ),
            None => eprintln!(
                "uvo reproduce: the recorded predictions of {}",
                m.run_name()
            ),
        }
        // The fixed interval of Table II is fitted on the validation errors of the models with covariances.
        let needs_val: &[_] = if m.loss == "uvo" || m.loss == "nll" {
            &val
        } else {
            &[]
        };
        preds.push(predict_model(
            &gpu,
            m,
            &test,
            needs_val,
            &unseen,
            &predictions_dir(&out, m),
        )?);
    }
    timing.inference_seconds = t.elapsed().as_secs_f64();
    if !not_finished.is_empty() {
        return Ok(ReproduceOutcome::Unfinished {
            recorded: models.iter().map(TrainedModel::run_name).collect(),
            not_finished,
            wall_seconds: started.elapsed().as_secs_f64(),
        });
    }

    let t = Instant::now();
    let figures = out.join("figures");
    let train_gt = load_train_poses(&split)?;
    let test_scores = models
        .iter()
        .zip(&preds)
        .map(|(m, p)| score_predictions(&test, &p.test, &predictions_dir(&out, m).join("test")))
        .collect::<Result<Vec<_>>>()?;
    let base = table_odometry::baseline_figures(&train_gt, &test, &out.join("baseline"))?;
    let table1 = odometry_table(&models, &test_scores, &base, &split.test);
    let paired_test = paired::paired_differences(
        &model_scores(&models, &test_scores),
        &LOSSES.map(|l| l.name()),
    );
    let unseen_tables = if unseen.is_empty() {
        None
    } else {
        let scores = models
            .iter()
            .zip(&preds)
            .map(|(m, p)| {
                score_predictions(&unseen, &p.unseen, &predictions_dir(&out, m).join("unseen"))
            })
            .collect::<Result<Vec<_>>>()?;
        let ubase =
            table_odometry::baseline_figures(&train_gt, &unseen, &out.join("baseline-unseen"))?;
        let names: Vec<String> = unseen.iter().map(|s| s.name.clone()).collect();
        let paired =
            paired::paired_differences(&model_scores(&models, &scores), &LOSSES.map(|l| l.name()));
        Some((
            odometry_table(&models, &scores, &ubase, &names),
            paired,
            scores,
            ubase,
        ))
    };

    let uvo: Vec<(&TrainedModel, &ModelPredictions)> = models
        .iter()
        .zip(&preds)
        .filter(|(m, _)| m.loss == "uvo")
        .collect();
    let of_loss = |loss: &str| -> Vec<(&TrainedModel, &ModelPredictions)> {
        models
            .iter()
            .zip(&preds)
            .filter(|(m, _)| m.loss == loss)
            .collect()
    };
    let calibration_of = |loss: &str, stem: &str| {
        let per_seed: Vec<_> = of_loss(loss)
            .iter()
            .map(|(m, p)| {
                (
                    m.seed,
                    table_calibration::calibrate_model(&test, &p.test, &val, &p.val),
                )
            })
            .collect();
        table_calibration::table(loss, &per_seed, &figures, stem)
    };
    let table2 = calibration_of("uvo", "coverage")?;
    let table2_nll = calibration_of("nll", "coverage_nll")?;
    let mut table2_consistency = Vec::new();
    for loss in ["nll", "uvo"] {
        let per_seed: Vec<_> = of_loss(loss)
            .iter()
            .map(|(_, p)| table_consistency::model_consistency(&test, &p.test))
            .collect();
        table2_consistency.extend(table_consistency::rows(loss, &per_seed));
    }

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

    // Table III for every seed's uvo model.
    let t = Instant::now();
    if uvo.is_empty() {
        bail!("no uvo model");
    }
    let mut table3: Vec<table_loopclose::LoopTable> = Vec::new();
    for (m, _) in &uvo {
        let checkpoint = m.checkpoint.as_deref().with_context(|| {
            format!(
                "{}: the uvo run's parameters are not kept ({} holds no {})",
                m.run_name(),
                m.run_dir.display(),
                match m.evaluated {
                    plan::Evaluated::Best => "best.safetensors",
                    plan::Evaluated::FinalAverage => "average.safetensors",
                }
            )
        })?;
        table3.push(table_loopclose::loop_table(
            &gpu,
            m.seed,
            checkpoint,
            &split.loop_root,
            &split.loops,
            split.resize,
            &out.join("loopclose").join(format!("seed{}", m.seed)),
        ));
    }
    timing.loopclose_seconds = t.elapsed().as_secs_f64();

    let shown = |p: &std::path::Path| -> String {
        o.out
            .join(p.strip_prefix(&out).unwrap_or(p))
            .display()
            .to_string()
    };
    let pairs_per_step = (plan.train.batch * plan.train.seq_len) as u64;
    let test_agreements: Vec<_> = preds
        .iter()
        .map(|p| {
            let gt: Vec<&[crate::lie::Pose]> = test.iter().map(|s| s.gt.as_slice()).collect();
            summary::step_agreement(&p.test, &gt)
        })
        .collect();
    let records = models
        .iter()
        .enumerate()
        .map(|(i, m)| {
            summary::record(summary::RunInputs {
                model: m,
                pairs_per_step,
                predictions: shown(&predictions_dir(&out, m).join("test")),
                checkpoint: m
                    .checkpoint
                    .as_deref()
                    .filter(|_| m.loss == "uvo")
                    .map(shown),
                run_record_dir: shown(&records_dir.join(m.run_name())),
                test: summary::HeldOut::of(&test_scores[i], &base),
                test_agreement: test_agreements[i],
                unseen: unseen_tables
                    .as_ref()
                    .map(|(_, _, scores, ubase)| summary::HeldOut::of(&scores[i], ubase)),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let summary = summary::summary(
        records,
        shown(&out.join("gt")),
        split.unseen.as_ref().map(|_| shown(&out.join("gt-unseen"))),
    );
    write_atomic(
        &out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    timing.wall_seconds = started.elapsed().as_secs_f64();

    let (table1_unseen, paired_unseen) = match unseen_tables {
        Some((t, p, _, _)) => (Some(t), Some(p)),
        None => (None, None),
    };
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
        paired_test,
        table1_unseen,
        paired_unseen,
        summary,
        table2,
        table2_nll,
        table2_consistency,
        weighting,
        table3,
        timing,
    };
    let (report, json) = report::write(&r, &out)?;
    Ok(ReproduceOutcome::Written {
        report,
        json,
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}

/// Where a model's predictions go: `DIR/predictions/LOSS-seedS/{test,val,unseen}`.
fn predictions_dir(out: &std::path::Path, m: &TrainedModel) -> PathBuf {
    out.join("predictions").join(m.run_name())
}

fn score_predictions(
    seqs: &[predictions::LoadedSequence],
    preds: &[crate::infer::SequencePrediction],
    dir: &std::path::Path,
) -> Result<crate::eval::evaluate::EvalFigures> {
    table_odometry::score(
        seqs,
        &preds.iter().map(|s| s.global_poses()).collect::<Vec<_>>(),
        dir,
    )
}

/// Table I (on one set of sequences) from every model's figures and the baseline's.
fn odometry_table(
    models: &[TrainedModel],
    scores: &[crate::eval::evaluate::EvalFigures],
    base: &crate::eval::evaluate::EvalFigures,
    names: &[String],
) -> table_odometry::OdometryTable {
    let mut rows = Vec::new();
    for loss in LOSSES.map(|l| l.name()) {
        let figs: Vec<_> = models
            .iter()
            .zip(scores)
            .filter(|(m, _)| m.loss == loss)
            .map(|(_, f)| f.clone())
            .collect();
        rows.push(table_odometry::row(
            table_odometry::loss_label(loss),
            loss,
            &figs,
        ));
    }
    let segments = base.sequences.iter().map(|s| s.segments).collect();
    rows.push(table_odometry::row(
        "mean-motion baseline (reference)",
        "baseline",
        std::slice::from_ref(base),
    ));
    table_odometry::table(names.to_vec(), segments, rows)
}

fn model_scores(
    models: &[TrainedModel],
    scores: &[crate::eval::evaluate::EvalFigures],
) -> Vec<paired::ModelScore> {
    models
        .iter()
        .zip(scores)
        .map(|(m, f)| paired::ModelScore {
            loss: m.loss.clone(),
            seed: m.seed,
            t_rel_pct: f.pooled.t_rel_pct,
            r_deg_per_100m: f.pooled.r_deg_per_100m,
        })
        .collect()
}

fn all_sequences(split: &data::DataSplit) -> Vec<String> {
    split
        .train
        .iter()
        .chain(&split.val)
        .chain(&split.test)
        .cloned()
        .collect()
}

fn load_train_poses(split: &data::DataSplit) -> Result<Vec<Vec<crate::lie::Pose>>> {
    split
        .train
        .iter()
        .map(|n| crate::lie::pose_file::read_poses(&crate::data::kitti::pose_path(&split.root, n)))
        .collect()
}
