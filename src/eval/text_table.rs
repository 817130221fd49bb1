//! The aligned text tables `uvo eval` prints without `--json`.

use super::evaluate::EvalFigures;
use super::kitti_metric::SEGMENT_LENGTHS_M;

/// A figure with two decimals, or "-" when no segment was long enough.
fn figure(v: f64, segments: usize) -> String {
    if segments == 0 {
        "-".into()
    } else {
        format!("{v:.2}")
    }
}

/// Right-aligns every column to its widest cell; the first column left-aligned.
pub fn aligned(rows: &[Vec<String>]) -> String {
    let cols = rows.iter().map(|r| r.len()).max().unwrap_or(0);
    let widths: Vec<usize> = (0..cols)
        .map(|c| {
            rows.iter()
                .filter_map(|r| r.get(c))
                .map(|s| s.chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for r in rows {
        let cells: Vec<String> = r
            .iter()
            .enumerate()
            .map(|(c, s)| {
                if c == 0 {
                    format!("{s:<w$}", w = widths[c])
                } else {
                    format!("{s:>w$}", w = widths[c])
                }
            })
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
    }
    out
}

/// The main table, one row per sequence plus the pooled and mean rows.
pub fn summary_rows(f: &EvalFigures) -> Vec<Vec<String>> {
    let sim3 = f.sequences.iter().any(|s| s.sim3_scale.is_some());
    let align = f
        .sequences
        .first()
        .map(|s| s.ate_align.name())
        .unwrap_or("none");
    let mut header: Vec<String> = ["seq", "frames", "segments", "t_rel %", "r_rel deg/100m"]
        .map(String::from)
        .to_vec();
    header.push(format!("ATE m ({align})"));
    if sim3 {
        header.push("sim3 scale".into());
    }
    header.extend(
        [
            "RPE t m mean",
            "RPE t m rmse",
            "RPE r deg mean",
            "RPE r deg rmse",
        ]
        .map(String::from),
    );
    let mut rows = vec![header];
    for s in &f.sequences {
        let mut r = vec![
            s.name.clone(),
            s.frames.to_string(),
            s.segments.to_string(),
            figure(s.t_rel_pct, s.segments),
            figure(s.r_deg_per_100m, s.segments),
            format!("{:.3}", s.ate_rmse_m),
        ];
        if sim3 {
            r.push(s.sim3_scale.map(|v| format!("{v:.4}")).unwrap_or_default());
        }
        r.extend([
            format!("{:.4}", s.rpe_trans_mean_m),
            format!("{:.4}", s.rpe_trans_m),
            format!("{:.4}", s.rpe_rot_mean_deg),
            format!("{:.4}", s.rpe_rot_deg),
        ]);
        rows.push(r);
    }
    rows.push(vec![
        "pooled (benchmark)".into(),
        String::new(),
        f.pooled.segments.to_string(),
        figure(f.pooled.t_rel_pct, f.pooled.segments),
        figure(f.pooled.r_deg_per_100m, f.pooled.segments),
    ]);
    rows.push(vec![
        "mean of sequences".into(),
        String::new(),
        String::new(),
        figure(
            f.mean_of_sequences.t_rel_pct,
            f.mean_of_sequences.scored_sequences,
        ),
        figure(
            f.mean_of_sequences.r_deg_per_100m,
            f.mean_of_sequences.scored_sequences,
        ),
    ]);
    rows
}

/// Per segment length: `t_rel % / r_rel deg/100m (segments)` per sequence.
pub fn per_length_rows(f: &EvalFigures) -> Vec<Vec<String>> {
    let mut header = vec!["length m".to_string()];
    for s in &f.sequences {
        header.extend([
            format!("{} segs", s.name),
            format!("{} t_rel %", s.name),
            format!("{} r deg/100m", s.name),
        ]);
    }
    let mut rows = vec![header];
    for (i, len) in SEGMENT_LENGTHS_M.iter().enumerate() {
        let mut r = vec![format!("{len:.0}")];
        for s in &f.sequences {
            let l = &s.per_length[i];
            r.extend([
                l.segments.to_string(),
                figure(l.t_rel_pct, l.segments),
                figure(l.r_deg_per_100m, l.segments),
            ]);
        }
        rows.push(r);
    }
    rows
}

/// Calibration of one sequence: per k and axis, out-of-range % and mean width
/// of the predicted interval (and of the fixed one, when fitted).
pub fn calibration_rows(f: &EvalFigures, seq: usize) -> Option<Vec<Vec<String>>> {
    let c = f.sequences[seq].calibration.as_ref()?;
    let mut header = vec!["k".to_string(), "Gaussian out %".to_string()];
    for a in &c.axes {
        header.push(format!("{a} out %"));
        header.push(format!("{a} width"));
    }
    let mut rows = vec![header];
    for row in &c.table {
        let mut r = vec![
            format!("{:.0} predicted", row.k),
            format!("{:.2}", row.expected_out_of_range_pct),
        ];
        for a in &row.predicted {
            r.push(format!("{:.2}", a.out_of_range_pct));
            r.push(format!("{:.3e}", a.mean_width));
        }
        rows.push(r);
        if let Some(fixed) = &row.fixed {
            let mut r = vec![
                format!("{:.0} fixed", row.k),
                format!("{:.2}", row.expected_out_of_range_pct),
            ];
            for a in fixed {
                r.push(format!("{:.2}", a.out_of_range_pct));
                r.push(format!("{:.3e}", a.mean_width));
            }
            rows.push(r);
        }
    }
    Some(rows)
}

/// What the tables show as "-": the sequences with no segment of 100 m or
/// more of ground-truth path, whose KITTI figures do not exist (a 0.0 would
/// read as a perfect score).
pub fn no_segment_note(f: &EvalFigures) -> Option<String> {
    let missing: Vec<&str> = f
        .sequences
        .iter()
        .filter(|s| s.segments == 0)
        .map(|s| s.name.as_str())
        .collect();
    if missing.is_empty() {
        return None;
    }
    Some(format!(
        "no segment: sequence {} has no segment of 100 m or more of ground-truth path, so its t_rel and r_rel are undefined{}",
        missing.join(", "),
        if f.mean_of_sequences.scored_sequences == 0 {
            " (and so are the pooled and mean figures)"
        } else {
            ""
        }
    ))
}

pub fn format_text(f: &EvalFigures) -> String {
    let mut out = aligned(&summary_rows(f));
    if let Some(note) = no_segment_note(f) {
        out.push_str(&format!("{note}\n"));
    }
    out.push_str("\nper segment length\n");
    out.push_str(&aligned(&per_length_rows(f)));
    for (i, s) in f.sequences.iter().enumerate() {
        if let Some(rows) = calibration_rows(f, i) {
            let c = s.calibration.as_ref().expect("rows exist");
            out.push_str(&format!(
                "\nuncertainty calibration, sequence {} ({} steps, Gaussian NLL {:.4} nats/step)\n",
                s.name, c.steps, c.gaussian_nll
            ));
            out.push_str(&aligned(&rows));
        }
    }
    out
}
