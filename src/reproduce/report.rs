//! `DIR/REPRODUCTION.md` and `DIR/reproduction.json` (`DIR/summary.json` is
//! written by `summary`): every table and
//! figure, the data, network, budget, seeds, commands and timings, and a
//! summary computed from the numbers (it says so when UVO does not win).

use super::data::DataSplit;
use super::paired::{self, PairedRow};
use super::plan::{Evaluated, ScalePlan};
use super::runs::TrainedModel;
use super::summary::{Summary, LEARNED_RATIO};
use super::table_calibration::CalibrationTable;
use super::table_consistency::{self, ConsistencyRow};
use super::table_loopclose::LoopTable;
use super::table_odometry::OdometryTable;
use super::weighting_figure::WeightingResult;
use crate::files::write_atomic;
use anyhow::Result;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Default, Serialize)]
pub struct Timing {
    pub data_seconds: f64,
    pub training_seconds: f64,
    pub inference_seconds: f64,
    pub tables_seconds: f64,
    pub loopclose_seconds: f64,
    pub wall_seconds: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Reproduction {
    pub scale: ScalePlan,
    pub seeds: Vec<u64>,
    pub command_line: String,
    pub adapter: String,
    pub git_revision: String,
    pub split: DataSplit,
    pub preset: String,
    pub models: Vec<TrainedModel>,
    pub table1: OdometryTable,
    /// `uvo` minus each other loss, seed by seed, on the test sequences.
    pub paired_test: Vec<PairedRow>,
    /// The same models on the world of an unseen seed (synthetic data only).
    pub table1_unseen: Option<OdometryTable>,
    pub paired_unseen: Option<Vec<PairedRow>>,
    /// `summary.json`: one record per run.
    pub summary: Summary,
    pub table2: CalibrationTable,
    /// The same for the `nll` models.
    pub table2_nll: CalibrationTable,
    /// NEES, NLL and coverage of single steps and compounded windows, `nll` and `uvo`.
    pub table2_consistency: Vec<ConsistencyRow>,
    pub weighting: WeightingResult,
    /// One per `uvo` seed.
    pub table3: Vec<LoopTable>,
    pub timing: Timing,
}

fn rel(path: &Path, dir: &Path) -> String {
    path.strip_prefix(dir).unwrap_or(path).display().to_string()
}

fn figure(s: &mut String, title: &str, files: &(PathBuf, PathBuf), dir: &Path) {
    let _ = writeln!(
        s,
        "![{title}]({}) ([SVG]({}))\n",
        rel(&files.0, dir),
        rel(&files.1, dir)
    );
}

/// Table I in words: which loss is best, where UVO ranks, and the baseline.
fn odometry_summary(t: &OdometryTable) -> String {
    let mut s = String::new();
    let learned: Vec<_> = t.rows.iter().filter(|r| r.loss != "baseline").collect();
    let base = t.rows.iter().find(|r| r.loss == "baseline");
    let uvo = learned.iter().find(|r| r.loss == "uvo");
    let (best_t, best_r) = t.best_learned();
    if let (Some(u), Some(bt), Some(br)) = (uvo, best_t, best_r) {
        let rank = |f: fn(&super::table_odometry::OdometryRow) -> f64| {
            1 + learned.iter().filter(|r| f(r) < f(u)).count()
        };
        let rt = rank(|r| r.average.t_rel_pct.mean);
        let rr = rank(|r| r.average.r_deg_per_100m.mean);
        let _ = write!(
            s,
            "- **Table I:** lowest average t_rel: {} ({:.2} %); lowest average r_rel: {} ({:.2} deg/100 m). UVO ranks {rt} of {} on t_rel ({:.2} %) and {rr} of {} on r_rel ({:.2} deg/100 m). ",
            bt.label,
            bt.average.t_rel_pct.mean,
            br.label,
            br.average.r_deg_per_100m.mean,
            learned.len(),
            u.average.t_rel_pct.mean,
            learned.len(),
            u.average.r_deg_per_100m.mean
        );
        let _ = write!(
            s,
            "{}",
            if rt == 1 && rr == 1 {
                "Here UVO wins on both, as the paper claims. "
            } else {
                "Here UVO does **not** win on both, unlike the paper's claim. "
            }
        );
        if let Some(b) = base {
            let beat = learned
                .iter()
                .filter(|r| {
                    r.average.t_rel_pct.mean < b.average.t_rel_pct.mean
                        && r.average.r_deg_per_100m.mean < b.average.r_deg_per_100m.mean
                })
                .count();
            let _ = write!(
                s,
                "The mean-motion baseline scores {:.2} % / {:.2} deg/100 m; {beat} of the {} trained models beat it on both.",
                b.average.t_rel_pct.mean,
                b.average.r_deg_per_100m.mean,
                learned.len()
            );
        }
        let _ = writeln!(s);
    }
    s
}

/// The paired differences in words: on how many seeds uvo is the lower.
fn paired_summary(rows: &[PairedRow], what: &str) -> String {
    let mut s = format!("- **Paired by seed ({what}):**");
    for r in rows {
        let n = r.seeds.len();
        let _ = write!(
            s,
            " against `{}`, uvo is lower on t_rel on {} of {n} seeds (Δ {} %) and on r_rel on {} of {n} (Δ {} deg/100 m);",
            r.against,
            r.uvo_wins_t,
            r.t_rel_pct.show(2),
            r.uvo_wins_r,
            r.r_deg_per_100m.show(2)
        );
    }
    s.pop();
    s.push_str(".\n");
    s
}

/// Table II in words: mean |observed - expected| out-of-range share over axes.
fn calibration_summary(t: &CalibrationTable) -> String {
    let mut s = String::new();
    if t.rows.is_empty() {
        let _ = writeln!(s, "- **Table II:** no `uvo` model gave usable covariances.");
        return s;
    }
    let _ = write!(s, "- **Table II:** mean over the six axes of |observed - expected| out-of-range share, uvo vs fixed interval:");
    let mut uvo_better = 0;
    for r in &t.rows {
        let dev = |f: &dyn Fn(&super::table_calibration::AxisCell) -> f64| {
            r.axes
                .iter()
                .map(|a| (f(a) - r.expected_out_of_range_pct).abs())
                .sum::<f64>()
                / r.axes.len() as f64
        };
        let (u, f) = (
            dev(&|a| a.uvo_out_of_range_pct.mean),
            dev(&|a| a.fixed_out_of_range_pct.mean),
        );
        uvo_better += usize::from(u < f);
        let _ = write!(s, " +-{} sigma: {u:.1} vs {f:.1} points;", r.k);
    }
    let _ = writeln!(
        s,
        " the uvo intervals are closer to nominal at {uvo_better} of {} levels{}.",
        t.rows.len(),
        if uvo_better == t.rows.len() {
            " (the paper's claim holds here)"
        } else {
            " (the paper's claim does **not** fully hold here)"
        }
    );
    s
}

fn loop_summary(t: &LoopTable) -> String {
    let seed = t.seed;
    let mut s = String::new();
    for q in &t.sequences {
        let row = |label: &str| q.rows.iter().find(|r| r.label == label);
        match (
            row("no loops"),
            row("loops, fixed covariance"),
            row("loops, network covariance"),
        ) {
            (Some(n), Some(f), Some(w)) => {
                let _ = writeln!(
                    s,
                    "- **Table III, seed {seed}, sequence {}:** unaligned t: no loops {:.2} %, fixed covariance {:.2} %, network covariance {:.2} %; the network covariance is {} no loops and {} the fixed covariance.",
                    q.sequence,
                    n.unaligned_t_pct,
                    f.unaligned_t_pct,
                    w.unaligned_t_pct,
                    if w.unaligned_t_pct < n.unaligned_t_pct { "better than" } else { "**not** better than" },
                    if w.unaligned_t_pct < f.unaligned_t_pct { "better than" } else { "**not** better than" }
                );
            }
            _ => {
                let why = q.error.clone().unwrap_or_else(|| "no ground truth".into());
                let _ = writeln!(
                    s,
                    "- **Table III, seed {seed}, sequence {}:** no table ({why}).",
                    q.sequence
                );
            }
        }
    }
    s
}

pub fn markdown(r: &Reproduction, dir: &Path) -> String {
    let mut s = String::new();
    let p = &r.scale;
    let _ = writeln!(
        s,
        "# Reproduction of the paper's experiments (scale `{}`)\n",
        p.scale.name()
    );
    let _ = writeln!(
        s,
        "Written by `{}` on {}, git revision `{}`. Wall time **{:.1} min** ({:.0} s).\n",
        r.command_line,
        r.adapter,
        r.git_revision,
        r.timing.wall_seconds / 60.0,
        r.timing.wall_seconds
    );

    let _ = writeln!(s, "## Summary\n");
    let frames = p.train.steps as usize * p.train.batch * p.train.seq_len;
    let learned = r.summary.runs.iter().filter(|x| x.learned).count();
    let _ = writeln!(
        s,
        "- **Budget:** every model saw {} frame pairs ({} steps of {} x {}). {learned} of the {} runs learned odometry (held-out pooled t_rel and r_rel both at most {LEARNED_RATIO}x the mean-motion baseline's). {}",
        frames,
        p.train.steps,
        p.train.batch,
        p.train.seq_len,
        r.summary.runs.len(),
        if r.summary.every_run_learned {
            "The comparison below is between models that learned."
        } else {
            "**Not every run learned: the comparison below is not a test of the paper's claims** where a run did not."
        }
    );
    s += &odometry_summary(&r.table1);
    s += &paired_summary(&r.paired_test, "test sequences");
    if let Some(p) = &r.paired_unseen {
        s += &paired_summary(p, "unseen world");
    }
    s += &calibration_summary(&r.table2);
    for t in &r.table3 {
        s += &loop_summary(t);
    }
    let _ = writeln!(s);

    let _ = writeln!(s, "## Setup\n");
    let sp = &r.split;
    let _ = writeln!(s, "- Data ({}): `{}`; train {}, validation {}, held-out test {}; loop closure: `{}` sequences {}.", sp.source, sp.root.display(), sp.train.join(", "), sp.val.join(", "), sp.test.join(", "), sp.loop_root.display(), sp.loops.join(", "));
    if sp.source == "synthetic" {
        let w = &p.world;
        let _ = writeln!(
            s,
            "- Synthetic world: seed {}, {} + {} + {} sequences of {} frames, each on its own route and street layout (no test route is trained on); {} loop sequence(s) of {} frames with revisits (`--loops`), from a different seed.",
            w.seed, w.train_sequences, w.val_sequences, w.test_sequences, w.frames, w.loop_sequences, w.loop_frames
        );
    }
    let n = &p.network;
    let _ = writeln!(
        s,
        "- Network: `{}`: {}x{} input, conv widths {:?}, LSTM {} x {}, FC {}. Why: {}.",
        r.preset,
        n.image_width,
        n.image_height,
        n.conv_widths,
        n.lstm_hidden,
        n.lstm_layers,
        n.fc_width,
        p.rationale
    );
    let t = &p.train;
    let mut extras = Vec::new();
    if t.needs_encoder {
        extras.push("every run from the same flow-pretrained encoder".to_string());
    }
    if t.mean_warmup > 0 {
        extras.push(format!("the first {} steps of every run train the means alone with the standardised squared error (`--mean-warmup`), then the run's loss", t.mean_warmup));
    }
    if t.standardised_squared_losses {
        extras.push("the squared losses weigh each axis by its inverse training variance".into());
    }
    if t.ema_decay > 0.0 {
        extras.push(format!(
            "validation scores an exponential moving average of the weights (decay {})",
            t.ema_decay
        ));
    }
    if t.bn_refresh_batches > 0 {
        extras.push(format!(
            "before each validation the batch-norm statistics of the validated weights are estimated again over {} fixed training batches (`--bn-refresh-batches`)",
            t.bn_refresh_batches
        ));
    }
    if t.select_after > 0 {
        extras.push(match t.evaluated {
            Evaluated::Best => format!(
                "the evaluated checkpoint is chosen among the validations after step {} (`--select-after`)",
                t.select_after
            ),
            Evaluated::FinalAverage => format!(
                "`best.safetensors` is kept among the validations after step {} (`--select-after`) but not scored",
                t.select_after
            ),
        });
    }
    let _ = writeln!(
        s,
        "- Training, the same for every loss and seed: {} steps, batch {} x {} frames, windows up to {}, Adam lr {} with {} warm-up steps and cosine decay to {} lr, gradient clip {}, jitter {}, mirror {}{}; {}. Seeds: {:?}.\n",
        t.steps, t.batch, t.seq_len, t.window, t.lr, t.warmup_steps, t.final_lr_fraction, t.clip_norm, t.jitter, t.mirror_probability,
        extras.iter().map(|e| format!("; {e}")).collect::<String>(),
        match (t.validate_every, t.evaluated) {
            (_, Evaluated::FinalAverage) => format!("the evaluated parameters are {}; validation every {} steps, logged", t.evaluated.describe(), t.validate_every),
            (0, Evaluated::Best) => "validation at the end only (the evaluated checkpoint is the last)".to_string(),
            (every, Evaluated::Best) => format!("validation every {every} steps, the evaluated checkpoint {}", t.evaluated.describe()),
        },
        r.seeds
    );
    let _ = writeln!(s, "| loss | seed | steps | best step | scored step | training (s) | reused | test t / r vs baseline | forward / yaw step correlation (test) | forward / yaw step gain (test) | learned | checkpoint |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let two_digits = |c: Option<f64>| c.map_or("-".to_string(), |c| format!("{c:.2}"));
    for (m, x) in r.models.iter().zip(&r.summary.runs) {
        let step = |b: Option<u64>| b.map_or("-".to_string(), |b| b.to_string());
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.0} | {} | {:.2}x / {:.2}x | {} / {} | {} / {} | {} | `{}` |",
            m.loss,
            m.seed,
            m.steps,
            step(m.best_step),
            match m.evaluated {
                Evaluated::Best => step(m.scored_step),
                Evaluated::FinalAverage => format!("{} (final average)", step(m.scored_step)),
            },
            m.train_seconds,
            if m.reused { "yes" } else { "no" },
            x.test.t_ratio,
            x.test.r_ratio,
            two_digits(x.step_correlation.forward),
            two_digits(x.step_correlation.yaw),
            two_digits(x.step_gain.forward),
            two_digits(x.step_gain.yaw),
            if x.learned { "yes" } else { "**no**" },
            // A checkpoint outside the report (in `--runs`) is not one its reader can open.
            m.checkpoint
                .as_ref()
                .filter(|c| c.starts_with(dir))
                .map_or("not kept (its predictions are)".to_string(), |c| rel(
                    c, dir
                ))
        );
    }
    let _ = writeln!(s);

    let _ = writeln!(s, "## Table I: odometry on the held-out test sequences\n");
    let _ = writeln!(s, "KITTI metric (devkit-exact), mean ± sample standard deviation over {} seed(s). \"Avg.\" is the mean of the per-sequence figures (the paper's), \"pooled\" the benchmark's figure over all segments. Segments (100-800 m) per sequence: {}.\n", r.seeds.len(), r.table1.sequences.iter().zip(&r.table1.segments).map(|(n, k)| format!("{n}: {k}")).collect::<Vec<_>>().join(", "));
    s += &r.table1.markdown();
    let _ = writeln!(s, "\nPaired by seed (same head initialisation and window draw), pooled over the test sequences:\n");
    s += &paired::markdown(&r.paired_test);
    let _ = writeln!(s);
    if let (Some(t), Some(pd), Some(u)) = (&r.table1_unseen, &r.paired_unseen, &r.split.unseen) {
        let _ = writeln!(s, "### The same models on a world of an unseen seed\n");
        let _ = writeln!(s, "`{}` (seed {}), rendered as the training world but from another seed, so every route and street layout is new (as `uvo demo` scores its model). Segments per sequence: {}.\n", rel(&u.root, dir), u.seed, t.sequences.iter().zip(&t.segments).map(|(n, k)| format!("{n}: {k}")).collect::<Vec<_>>().join(", "));
        s += &t.markdown();
        let _ = writeln!(s, "\nPaired by seed, pooled over the unseen world:\n");
        s += &paired::markdown(pd);
        let _ = writeln!(s);
    }

    let _ = writeln!(s, "## Table II: calibration of the `uvo` intervals\n");
    let t2 = &r.table2;
    let _ = writeln!(s, "Per-step errors of the {} test steps against the `uvo` model's `+-k sigma` interval and against a fixed per-axis interval with the same nominal coverage fitted on the validation split (same model). Mean interval: full width (m for rho, rad for phi). Seeds {:?}{}.\n", t2.steps, t2.seeds, if t2.unusable_seeds.is_empty() { String::new() } else { format!("; left out (covariances not finite): {:?}", t2.unusable_seeds) });
    calibration_section(&mut s, t2, dir);
    let t2n = &r.table2_nll;
    let _ = writeln!(s, "### The `nll` intervals\n\nThe same for the `nll` models (the incremental NLL alone), seeds {:?}.\n", t2n.seeds);
    calibration_section(&mut s, t2n, dir);
    let _ = writeln!(s, "### Consistency of steps and compounded windows\n\nThe `uvo eval` consistency figures on the test sequences (error `log(T_est T_gt^-1)`, tangent `[rho; phi]`): windows of k steps compound the step covariances along the estimate with the 4th-order compounding and are scored against the composed ground truth (windows overlap). Mean over seeds (± spread in the first table).\n");
    s += &table_consistency::markdown(&r.table2_consistency);
    let _ = writeln!(s);

    let _ = writeln!(s, "## The weighting figure\n");
    let _ = writeln!(s, "(a) The `uvo` model's normalised precision `|Sigma^-1|^(1/3)` of compounded windows (4th-order compounding) against the number of steps; (b) the composed-loss term against the window length on the test steps: `uvo`'s `r^T Sigma_w^-1 r` (and its whole NLL term) against `mse-composed`'s weighted square (rotation weight 100), each divided by its one-step value in the figure. Mean ± spread over seeds.\n");
    for f in &r.weighting.figures {
        figure(&mut s, "weighting", f, dir);
    }
    s += &r.weighting.markdown();
    let _ = writeln!(s);

    let _ = writeln!(s, "## Table III: loop closure\n");
    for t in &r.table3 {
        let _ = writeln!(
            s,
            "### Seed {}\n\nWith the `uvo` model of seed {} (`{}`).\n",
            t.seed,
            t.seed,
            rel(&t.checkpoint, dir)
        );
        s += &t.markdown();
    }

    let _ = writeln!(s, "## Commands\n\nEverything above, step by step (`uvo reproduce` runs these itself):\n\n```sh");
    for c in sp
        .commands
        .iter()
        .chain(r.models.iter().map(|m| &m.command))
        .chain(r.table3.iter().flat_map(|t| &t.commands))
    {
        let _ = writeln!(s, "{c}");
    }
    let _ = writeln!(s, "```\n");

    let tm = &r.timing;
    let _ = writeln!(s, "## Timing\n\n| phase | seconds |\n| --- | --- |");
    for (name, v) in [
        ("data (rendering or checks)", tm.data_seconds),
        ("training (all runs)", tm.training_seconds),
        ("inference", tm.inference_seconds),
        ("Tables I, II and weighting", tm.tables_seconds),
        ("loop closure", tm.loopclose_seconds),
        ("total wall time", tm.wall_seconds),
    ] {
        let _ = writeln!(s, "| {name} | {v:.1} |");
    }
    let _ = writeln!(s, "\nNumbers: `reproduction.json`.");
    s
}

/// One loss's interval table, its NLL and its coverage figure.
fn calibration_section(s: &mut String, t: &CalibrationTable, dir: &Path) {
    s.push_str(&t.markdown());
    if let Some(nll) = &t.gaussian_nll {
        let _ = writeln!(
            s,
            "Gaussian NLL of the test steps: {} nats per step.\n",
            nll.show(2)
        );
    }
    if let Some(f) = &t.figure {
        figure(s, &format!("coverage curve, {}", t.loss), f, dir);
    }
}

/// Writes both files atomically; returns (report, json).
pub fn write(r: &Reproduction, dir: &Path) -> Result<(PathBuf, PathBuf)> {
    let report = dir.join("REPRODUCTION.md");
    let json = dir.join("reproduction.json");
    write_atomic(&json, serde_json::to_string_pretty(r)?.as_bytes())?;
    write_atomic(&report, markdown(r, dir).as_bytes())?;
    Ok((report, json))
}
