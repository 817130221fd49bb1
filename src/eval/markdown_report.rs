//! `uvo eval --report FILE.md`: the tables and the figures in one Markdown file.

use super::evaluate::{EvalFigures, GlobalCovSource, SequenceDetail};
use super::text_table::{calibration_rows, per_length_rows, summary_rows};
use std::fmt::Write;

/// A Markdown table; the first row is the header.
pub fn table(rows: &[Vec<String>]) -> String {
    let mut out = String::new();
    let Some(header) = rows.first() else {
        return out;
    };
    let cols = header.len();
    let line = |r: &Vec<String>| {
        let cells: Vec<String> = (0..cols)
            .map(|c| r.get(c).cloned().unwrap_or_default())
            .collect();
        format!("| {} |\n", cells.join(" | "))
    };
    out.push_str(&line(header));
    out.push_str(&format!("|{}\n", " --- |".repeat(cols)));
    for r in &rows[1..] {
        out.push_str(&line(r));
    }
    out
}

/// A path as a Markdown link target: a space or a parenthesis would end
/// the link early, so those (and `%` itself) are percent-encoded, which
/// every renderer decodes back to the file's name.
pub fn link_target(path: &str) -> String {
    let mut out = String::with_capacity(path.len());
    for c in path.chars() {
        match c {
            ' ' | '(' | ')' | '<' | '>' | '%' | '[' | ']' => {
                out.push_str(&format!("%{:02X}", c as u32))
            }
            c => out.push(c),
        }
    }
    out
}

/// A figure as the report links it: its path relative to the report, and a title.
pub struct FigureLink {
    pub png_path: String,
    pub svg_path: String,
    pub title: String,
}

pub struct ReportContext<'a> {
    pub gt: &'a str,
    pub est: &'a str,
    pub cov: Option<&'a str>,
    pub fixed_from: Option<(&'a str, &'a str)>,
    pub alignment: &'a str,
}

pub fn markdown_report(
    f: &EvalFigures,
    details: &[SequenceDetail],
    ctx: &ReportContext,
    figures: &[FigureLink],
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Odometry evaluation\n");
    let _ = writeln!(s, "- ground truth: `{}`\n- estimate: `{}`", ctx.gt, ctx.est);
    if let Some(c) = ctx.cov {
        let _ = writeln!(s, "- per-step covariances: `{c}`");
    }
    if let Some((e, g)) = ctx.fixed_from {
        let _ = writeln!(
            s,
            "- fixed intervals fitted on: estimate `{e}`, ground truth `{g}`"
        );
    }
    let _ = writeln!(s, "- ATE alignment: {}\n", ctx.alignment);
    let _ = writeln!(
        s,
        "KITTI odometry metric as its development kit computes it: segments of 100..800 m of ground-truth \
         path, starting every 10th frame. *pooled* is the benchmark figure (mean over all segments of all \
         sequences); *mean of sequences* averages the per-sequence figures (the paper's \"Avg.\" rows). \
         RPE is over one-frame steps.\n"
    );
    let _ = writeln!(s, "## Summary\n\n{}", table(&summary_rows(f)));
    if let Some(note) = super::text_table::no_segment_note(f) {
        let _ = writeln!(s, "{note}.\n");
    }
    let _ = writeln!(s, "## Per segment length\n\n{}", table(&per_length_rows(f)));
    for (i, seq) in f.sequences.iter().enumerate() {
        if let (Some(rows), Some(c)) = (calibration_rows(f, i), seq.calibration.as_ref()) {
            let _ = writeln!(
                s,
                "## Uncertainty calibration, sequence {}\n\n{} steps; Gaussian NLL {:.4} nats per step. \
                 *out %*: share of steps whose true error on the axis lies outside the interval; *width*: its \
                 mean full width (m for rho, rad for phi). *fixed*: one interval per axis fitted on the \
                 validation pair to the same nominal coverage.\n\n{}",
                seq.name,
                c.steps,
                c.gaussian_nll,
                table(&rows)
            );
        }
    }
    if let Some(c) = &f.consistency {
        let _ = writeln!(
            s,
            "## Uncertainty consistency, all sequences\n\n{}",
            super::consistency::markdown(c, &f.window_lag_correlation)
        );
    }
    if details.iter().any(|d| d.global_cov.is_some()) {
        let _ = writeln!(s, "## Covariance ellipses\n");
        for d in details {
            if let Some((_, src)) = &d.global_cov {
                let how = match src {
                    GlobalCovSource::File => {
                        "read from the propagated global covariances beside the estimate"
                    }
                    GlobalCovSource::Propagated => {
                        "propagated from the per-step covariances with 4th-order compounding"
                    }
                };
                let _ = writeln!(s, "- sequence {}: {how}", d.name);
            }
        }
        let _ = writeln!(s);
    }
    if !figures.is_empty() {
        let _ = writeln!(s, "## Figures\n");
        for fig in figures {
            let _ = writeln!(
                s,
                "### {}\n\n![{}]({})\n\n[SVG]({})\n",
                fig.title,
                fig.title,
                link_target(&fig.png_path),
                link_target(&fig.svg_path)
            );
        }
    }
    s
}
