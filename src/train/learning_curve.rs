//! The learning curve of one or more training runs: held-out t_rel and r_rel
//! as ratios to the mean-motion baseline's, against frame pairs seen, read
//! from each run's `metrics.jsonl` validation lines. A run may carry pairs
//! seen before it (flow pretraining) as an offset, so that recipes are
//! compared at equal cost. Written as a figure (`.png` + `.svg`) and a
//! Markdown table.

use crate::eval::line_chart::{write_chart, LineChart, Series};
use anyhow::{bail, Context, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One run of the curve.
#[derive(Clone, Debug)]
pub struct CurveRun {
    pub label: String,
    pub dir: PathBuf,
    /// Frame pairs seen before this run's first step (e.g. by flow pretraining).
    pub offset_pairs: f64,
}

/// One validation of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct CurvePoint {
    pub pairs: f64,
    pub step: u64,
    pub t_ratio: f64,
    pub r_ratio: f64,
}

/// The validation points of a run's log, in step order.
pub fn read_points(run: &CurveRun) -> Result<Vec<CurvePoint>> {
    let path = run.dir.join("metrics.jsonl");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read the run's metrics", path.display()))?;
    let mut points = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue; // a line cut by a kill
        };
        let Some(val) = v.get("validation") else {
            continue;
        };
        let (Some(step), Some(pairs)) = (
            v.get("step").and_then(|s| s.as_u64()),
            v.get("pairs_seen").and_then(|p| p.as_f64()),
        ) else {
            bail!("{} line {}: a validation line without step or pairs_seen (a run older than the learning-curve fields)", path.display(), i + 1);
        };
        let (Some(t), Some(r)) = (
            val.get("t_ratio").and_then(|x| x.as_f64()),
            val.get("r_ratio").and_then(|x| x.as_f64()),
        ) else {
            bail!("{} line {}: validation without baseline ratios (no KITTI segment in the validation sequences?)", path.display(), i + 1);
        };
        points.push(CurvePoint {
            pairs: pairs + run.offset_pairs,
            step,
            t_ratio: t,
            r_ratio: r,
        });
    }
    if points.is_empty() {
        bail!("{}: no validation lines yet", path.display());
    }
    Ok(points)
}

/// Writes `STEM.png`, `STEM.svg` and `STEM.md` into `out`; returns the paths.
pub fn write_curve(runs: &[CurveRun], out: &Path, stem: &str) -> Result<Vec<PathBuf>> {
    if runs.is_empty() {
        bail!("give at least one --run LABEL=DIR");
    }
    let all: Vec<(CurveRun, Vec<CurvePoint>)> = runs
        .iter()
        .map(|r| Ok((r.clone(), read_points(r)?)))
        .collect::<Result<_>>()?;
    let mut series = Vec::new();
    for (i, (run, pts)) in all.iter().enumerate() {
        series.push(Series {
            label: format!("{}: t_rel", run.label),
            points: pts.iter().map(|p| (p.pairs / 1000.0, p.t_ratio)).collect(),
            color: i,
            dashed: false,
        });
        series.push(Series {
            label: format!("{}: r_rel", run.label),
            points: pts.iter().map(|p| (p.pairs / 1000.0, p.r_ratio)).collect(),
            color: i,
            dashed: true,
        });
    }
    let chart = LineChart {
        title: "Held-out error / mean-motion baseline".into(),
        x_label: "frame pairs seen (thousands)".into(),
        y_label: "ratio to the baseline (1 = mean step)".into(),
        log_y: true,
        diagonal: false,
        reference_y: Some((0.5, "target: 0.5x the baseline".into())),
        legend: plotters::prelude::SeriesLabelPosition::LowerLeft,
        series,
    };
    let (png, svg) = write_chart(&chart, out, stem)?;
    let mut md = String::new();
    writeln!(md, "| run | step | frame pairs seen | t_rel / baseline | r_rel / baseline |\n| --- | --- | --- | --- | --- |")?;
    for (run, pts) in &all {
        for p in pts {
            writeln!(
                md,
                "| {} | {} | {:.0} | {:.3} | {:.3} |",
                run.label, p.step, p.pairs, p.t_ratio, p.r_ratio
            )?;
        }
    }
    let table = out.join(format!("{stem}.md"));
    crate::files::write_atomic(&table, md.as_bytes())?;
    Ok(vec![png, svg, table])
}

/// Parses `LABEL=DIR` or `LABEL=DIR+PAIRS` (PAIRS counted before the run).
pub fn parse_run(spec: &str) -> Result<CurveRun> {
    let (label, rest) = spec
        .split_once('=')
        .with_context(|| format!("--run {spec:?}: expected LABEL=DIR or LABEL=DIR+PAIRS"))?;
    let (dir, offset) = match rest.rsplit_once('+') {
        Some((d, n)) if n.parse::<f64>().is_ok() => (d, n.parse::<f64>().expect("checked")),
        _ => (rest, 0.0),
    };
    if label.is_empty() || dir.is_empty() || !offset.is_finite() || offset < 0.0 {
        bail!("--run {spec:?}: expected LABEL=DIR or LABEL=DIR+PAIRS with a non-negative PAIRS");
    }
    Ok(CurveRun {
        label: label.to_string(),
        dir: dir.into(),
        offset_pairs: offset,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_specs_parse_and_bad_ones_are_refused() {
        let r = parse_run("b: bn=runs/b").unwrap();
        assert_eq!(
            (r.label.as_str(), r.dir.to_str().unwrap(), r.offset_pairs),
            ("b: bn", "runs/b", 0.0)
        );
        let r = parse_run("c=runs/c+30000").unwrap();
        assert_eq!(
            (r.dir.to_str().unwrap(), r.offset_pairs),
            ("runs/c", 30000.0)
        );
        assert!(parse_run("runs/c").is_err());
        assert!(parse_run("=runs/c").is_err());
    }

    #[test]
    fn points_come_from_validation_lines_with_the_offset() {
        let dir = std::env::temp_dir().join(format!("uvo-curve-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = concat!(
            "{\"step\":1,\"loss\":3.0}\n",
            "{\"step\":10,\"pairs_seen\":640.0,\"validation\":{\"t_ratio\":1.2,\"r_ratio\":0.9}}\n",
            "{\"step\":20,\"pairs_se", // cut by a kill
        );
        std::fs::write(dir.join("metrics.jsonl"), log).unwrap();
        let pts = read_points(&CurveRun {
            label: "x".into(),
            dir: dir.clone(),
            offset_pairs: 100.0,
        })
        .unwrap();
        assert_eq!(
            pts,
            vec![CurvePoint {
                pairs: 740.0,
                step: 10,
                t_ratio: 1.2,
                r_ratio: 0.9
            }]
        );
        std::fs::write(dir.join("metrics.jsonl"), "{\"step\":1,\"loss\":3.0}\n").unwrap();
        let err = read_points(&CurveRun {
            label: "x".into(),
            dir: dir.clone(),
            offset_pairs: 0.0,
        })
        .unwrap_err();
        assert!(
            format!("{err:#}").contains("no validation lines"),
            "{err:#}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
