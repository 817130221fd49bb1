//! What `uvo loopclose` prints and writes to `OUT/loopclose.md`: the table,
//! the detector against ground truth, and every setting that shaped them.

use super::gate::Verdict;
use super::options::LoopCloseOptions;
use super::run::LoopCloseOutcome;
use super::table::table_text;
use crate::eval::markdown_report::table;
use std::fmt::Write;

fn figure(v: f64) -> String {
    if v.is_nan() {
        "n/a".into()
    } else {
        format!("{v:.3}")
    }
}

fn diagonal(m: &nalgebra::Matrix6<f64>) -> String {
    let d: Vec<String> = m.diagonal().iter().map(|v| format!("{v:.4e}")).collect();
    format!("diag({})", d.join(", "))
}

fn verdict_name(v: Verdict) -> &'static str {
    match v {
        Verdict::Accepted => "accepted",
        Verdict::TooFar => "too far",
        Verdict::Inconsistent => "inconsistent",
        Verdict::Unusable => "covariance unusable",
    }
}

fn chosen(opts: &LoopCloseOptions) -> String {
    if opts.no_loops {
        "the odometry (--no-loops)".into()
    } else {
        format!("loops, {} covariance", opts.cov.name())
    }
}

fn detection_lines(o: &LoopCloseOutcome) -> Vec<String> {
    let d = &o.detector;
    let gate = if o.gate.consistency {
        format!(
            "gate: squared Mahalanobis distance <= {:.3}, |t| <= {} m",
            o.gate.threshold, o.gate.max_translation
        )
    } else {
        format!(
            "gate: |t| <= {} m only (--no-odometry-gate); {} of the candidates within squared Mahalanobis distance {:.3} of the odometry",
            o.gate.max_translation,
            o.consistent(),
            o.gate.threshold
        )
    };
    let mut out = vec![format!(
        "loop candidates (SeqSLAM): {}; accepted {}; rejected: {} too far, {} inconsistent, {} with an unusable covariance ({gate})",
        d.candidates,
        d.accepted,
        o.count(Verdict::TooFar),
        o.count(Verdict::Inconsistent),
        o.count(Verdict::Unusable),
    )];
    if d.revisit_source.is_empty() {
        out.push("detector precision / recall: need ground truth".into());
    } else {
        out.push(format!(
            "detector vs {} ground-truth revisit frames ({}): accepted loops precision {}, recall {}; candidates precision {}, recall {}",
            d.true_revisits,
            d.revisit_source,
            figure(d.precision),
            figure(d.recall),
            figure(d.candidate_precision),
            figure(d.candidate_recall)
        ));
    }
    out
}

fn solve_line(label: &str, s: &crate::posegraph::SolveReport) -> String {
    format!(
        "{label}: cost {:.6e} -> {:.6e}, {} iterations, {} ({:.3} s)",
        s.initial_cost,
        s.final_cost,
        s.iterations,
        s.stop_reason,
        s.time.as_secs_f64()
    )
}

/// The text `uvo loopclose` prints.
pub fn text_summary(o: &LoopCloseOutcome, opts: &LoopCloseOptions) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "uvo loopclose: sequence {}, {} frames, checkpoint {}",
        o.sequence,
        o.frames,
        opts.checkpoint.display()
    );
    for line in detection_lines(o) {
        let _ = writeln!(s, "{line}");
    }
    let _ = writeln!(s, "fixed covariance (every edge, fixed-covariance row): {} (the mean network step covariance's diagonal)", diagonal(&o.fixed_covariance));
    let _ = writeln!(
        s,
        "{}",
        solve_line("solve, fixed covariance", &o.fixed_solve)
    );
    let _ = writeln!(
        s,
        "{}",
        solve_line("solve, network covariance", &o.network_solve)
    );
    match &o.table_note {
        Some(note) => {
            let _ = writeln!(s, "{note}");
        }
        None => {
            let _ = writeln!(
                s,
                "\nTable III, sequence {} (KITTI metric over {} segments; aligned: Umeyama sim3):",
                o.sequence,
                o.rows.first().map_or(0, |r| r.segments)
            );
            s.push_str(&table_text(&o.rows));
            s.push('\n');
        }
    }
    let _ = writeln!(s, "{} <- {}", o.trajectory.display(), chosen(opts));
    let others: Vec<String> = o.files[1..]
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let _ = writeln!(s, "also wrote {}", others.join(", "));
    s
}

/// `OUT/loopclose.md`.
pub fn markdown(o: &LoopCloseOutcome, opts: &LoopCloseOptions) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# uvo loopclose: sequence {}\n", o.sequence);
    let _ = writeln!(s, "## Table III\n");
    match &o.table_note {
        Some(note) => {
            let _ = writeln!(s, "{note}.\n");
        }
        None => {
            let _ = writeln!(
                s,
                "KITTI t_rel / r_rel over {} segments of 100-800 m against `poses/{}.txt`; aligned: after Umeyama's sim3 alignment.\n",
                o.rows.first().map_or(0, |r| r.segments),
                o.sequence
            );
            s.push_str(&o.table_markdown);
            s.push('\n');
        }
    }
    let _ = writeln!(s, "## Loop detection\n");
    for line in detection_lines(o) {
        let _ = writeln!(s, "- {line}");
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "## Settings\n");
    let d = &opts.detector;
    let settings = [
        format!("checkpoint: `{}`", opts.checkpoint.display()),
        format!("data: `{}`, sequence {}, {} frames", opts.data.display(), o.sequence, o.frames),
        "odometry: the network over the whole sequence, LSTM state carried from step to step".into(),
        format!(
            "detector: SeqSLAM, thumbnails {}x{} (patch {}), trail {} frames, speed ratio {}..{} in {} steps, enhancement radius {}, margin {} beyond {} frames, exclusion {} frames",
            d.thumbnail.width, d.thumbnail.height, d.thumbnail.patch, d.trail, d.min_speed_ratio, d.max_speed_ratio, d.speed_steps, d.enhance_radius, d.min_margin, d.uniqueness_radius, d.exclusion
        ),
        "verification: the network on the image pair (matched, query) as a 2-frame sequence with a fresh LSTM state".into(),
        format!(
            "gate: r = log(Z O^-1) of the loop pose Z and the odometry O between the frames, squared Mahalanobis distance under Sigma_Z + Sigma_O (4th-order propagation) <= {:.4} (chi-square(6) quantile {}){}, loop translation <= {} m",
            o.gate.threshold,
            opts.gate_probability,
            if o.gate.consistency { "" } else { ": computed and reported, not applied (--no-odometry-gate)" },
            o.gate.max_translation
        ),
        format!("fixed covariance (every odometry and loop edge of the fixed-covariance solution): {}, the diagonal of the mean network step covariance", diagonal(&o.fixed_covariance)),
        solve_line("solve, fixed covariance", &o.fixed_solve),
        solve_line("solve, network covariance", &o.network_solve),
        format!("ground-truth revisits for scoring: within {} m horizontally, at least {} frames apart", opts.revisit_radius, opts.revisit_min_gap),
        format!("`{}`: {}", o.trajectory.display(), chosen(opts)),
    ];
    for line in settings {
        let _ = writeln!(s, "- {line}");
    }
    let _ = writeln!(s, "\n## Candidates\n");
    if o.checks.is_empty() {
        let _ = writeln!(s, "None.");
    } else {
        let mut rows = vec![[
            "query j",
            "matched i",
            "SeqSLAM score",
            "margin",
            "loop translation (m)",
            "Mahalanobis^2",
            "verdict",
        ]
        .map(String::from)
        .to_vec()];
        for c in &o.checks {
            rows.push(vec![
                c.candidate.query.to_string(),
                c.candidate.matched.to_string(),
                format!("{:.3}", c.candidate.score),
                format!("{:.3}", c.candidate.margin),
                format!("{:.3}", c.gate.translation),
                format!("{:.3}", c.gate.mahalanobis_sq),
                verdict_name(c.gate.verdict).into(),
            ]);
        }
        s.push_str(&table(&rows));
    }
    s
}
