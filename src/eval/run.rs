//! `uvo eval` end to end: read and check every input, compute, render the
//! figures and the report in memory, and only then write files (each
//! atomically), so bad input leaves nothing behind.

use super::ate::Alignment;
use super::calibration::{step_residuals, FixedInterval};
use super::evaluate::{evaluate, Evaluation};
use super::font::ensure_font;
use super::inputs::{pair_files, read_pose_pair, read_sequences};
use super::markdown_report::{markdown_report, FigureLink, ReportContext};
use super::plots::render_all;
use super::text_table::format_text;
use crate::files::Staged;
use anyhow::{Context, Result};
use std::path::{Component, Path, PathBuf};

pub struct EvalOptions {
    pub gt: PathBuf,
    pub est: PathBuf,
    pub cov: Option<PathBuf>,
    pub alignment: Alignment,
    /// (validation estimate, validation ground truth).
    pub fixed_interval_from: Option<(PathBuf, PathBuf)>,
    pub plots: Option<PathBuf>,
    pub report: Option<PathBuf>,
    /// Draw an ellipse every this many frames.
    pub ellipse_every: usize,
    /// Compound windows as if the steps' errors were independent, ignoring
    /// the lag correlations the covariances' writer recorded.
    pub independent_windows: bool,
}

pub struct EvalOutcome {
    pub evaluation: Evaluation,
    /// Files written (figures and report).
    pub written: Vec<PathBuf>,
    /// False when no font was found: figures carry no text.
    pub plot_text: bool,
}

/// Fits the fixed per-axis interval on a validation pair (files or folders, pooled).
pub fn fit_fixed_interval(val_est: &Path, val_gt: &Path) -> Result<FixedInterval> {
    let mut residuals = Vec::new();
    for (_, g, e) in pair_files(val_gt, val_est).context("--fixed-interval-from")? {
        let (gt, est) = read_pose_pair(&g, &e)?;
        residuals.extend(step_residuals(&gt, &est));
    }
    Ok(FixedInterval::fit(&residuals))
}

/// `target` relative to the folder `base` (both made absolute first).
fn relative_to(target: &Path, base: &Path) -> PathBuf {
    let (Ok(t), Ok(b)) = (std::path::absolute(target), std::path::absolute(base)) else {
        return target.to_path_buf();
    };
    let tc: Vec<Component> = t.components().collect();
    let bc: Vec<Component> = b.components().collect();
    let common = tc.iter().zip(&bc).take_while(|(a, b)| a == b).count();
    let mut out = PathBuf::new();
    for _ in common..bc.len() {
        out.push("..");
    }
    for c in &tc[common..] {
        out.push(c.as_os_str());
    }
    out
}

/// Where the figures go: `--plots DIR`, else beside the report in `<stem>_figures/`.
pub fn plots_dir(plots: Option<&Path>, report: Option<&Path>) -> Option<PathBuf> {
    if let Some(p) = plots {
        return Some(p.to_path_buf());
    }
    let r = report?;
    let stem = r
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "report".into());
    Some(r.with_file_name(format!("{stem}_figures")))
}

pub fn run_eval(opts: &EvalOptions) -> Result<EvalOutcome> {
    let mut inputs = read_sequences(&opts.gt, &opts.est, opts.cov.as_deref())?;
    if opts.independent_windows {
        for s in &mut inputs {
            s.lag_correlation.clear();
        }
    }
    let fixed = match &opts.fixed_interval_from {
        Some((e, g)) => Some(fit_fixed_interval(e, g)?),
        None => None,
    };
    let evaluation = evaluate(&inputs, opts.alignment, fixed.as_ref())?;

    let mut files: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    let mut plot_text = true;
    let dir = plots_dir(opts.plots.as_deref(), opts.report.as_deref());
    let mut links = Vec::new();
    if let Some(dir) = &dir {
        plot_text = ensure_font().is_some();
        let figs = render_all(
            &evaluation.figures,
            &evaluation.details,
            opts.ellipse_every,
            plot_text,
        )?;
        let report_dir = opts
            .report
            .as_ref()
            .map(|r| r.parent().unwrap_or(Path::new("")).to_path_buf());
        for fig in figs {
            let png = dir.join(format!("{}.png", fig.stem));
            let svg = dir.join(format!("{}.svg", fig.stem));
            if let Some(rd) = &report_dir {
                links.push(FigureLink {
                    png_path: relative_to(&png, rd).display().to_string(),
                    svg_path: relative_to(&svg, rd).display().to_string(),
                    title: fig.title.clone(),
                });
            }
            files.push((png, fig.png));
            files.push((svg, fig.svg.into_bytes()));
        }
    }
    if let Some(report) = &opts.report {
        let shown = |p: &Path| p.display().to_string();
        let (gt, est) = (shown(&opts.gt), shown(&opts.est));
        let cov = opts.cov.as_deref().map(shown);
        let fixed_from = opts
            .fixed_interval_from
            .as_ref()
            .map(|(e, g)| (shown(e), shown(g)));
        let ctx = ReportContext {
            gt: &gt,
            est: &est,
            cov: cov.as_deref(),
            fixed_from: fixed_from.as_ref().map(|(e, g)| (e.as_str(), g.as_str())),
            alignment: opts.alignment.name(),
        };
        let md = markdown_report(&evaluation.figures, &evaluation.details, &ctx, &links);
        files.push((report.clone(), md.into_bytes()));
    }

    // Every file written in full before any replaces an earlier one, the
    // report last: a full disk leaves the old report and its figures as they were.
    let mut staged = Vec::with_capacity(files.len());
    for (path, bytes) in &files {
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("{}: cannot create folder", parent.display()))?;
        }
        staged.push(Staged::write(path, bytes)?);
    }
    let mut written = Vec::with_capacity(staged.len());
    for s in staged {
        written.push(s.target().to_path_buf());
        s.commit()?;
    }
    Ok(EvalOutcome {
        evaluation,
        written,
        plot_text,
    })
}

/// The text printed without `--json`.
pub fn text_output(outcome: &EvalOutcome) -> String {
    format_text(&outcome.evaluation.figures)
}
