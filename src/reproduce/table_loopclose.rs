//! Table III: loop closure on the sequences with revisits, with the `uvo`
//! model (the first seed's): no loops / loops with a fixed covariance /
//! loops with the network's covariance, unaligned and Umeyama-aligned, and
//! the loop detector's precision and recall (`uvo::loopclose`).

use crate::gpu::Gpu;
use crate::loopclose::{run, CovarianceMode, LoopCloseOptions};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Clone, Debug, Serialize)]
pub struct LoopRow {
    pub label: String,
    pub unaligned_t_pct: f64,
    pub unaligned_r_deg_per_100m: f64,
    pub aligned_t_pct: f64,
    pub aligned_r_deg_per_100m: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Detector {
    pub candidates: usize,
    pub accepted: usize,
    /// Candidates whose pose agrees with the odometry within the
    /// chi-square(6) 0.99 gate, which this table does not apply.
    pub consistent: usize,
    pub true_revisits: usize,
    pub precision: f64,
    pub recall: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct LoopSequence {
    pub sequence: String,
    /// Empty when the sequence has no ground truth (or the run failed).
    pub rows: Vec<LoopRow>,
    pub detector: Option<Detector>,
    pub trajectory: Option<PathBuf>,
    pub seconds: f64,
    /// Why there is no result, when there is none.
    pub error: Option<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct LoopTable {
    /// The seed of the `uvo` model whose covariances are used.
    pub seed: u64,
    pub checkpoint: PathBuf,
    pub sequences: Vec<LoopSequence>,
    pub commands: Vec<String>,
}

/// Runs loop closure on every sequence; a failure is recorded for the
/// report rather than ending the reproduction (the other tables stand).
pub fn loop_table(
    gpu: &Arc<Gpu>,
    seed: u64,
    checkpoint: &Path,
    root: &Path,
    sequences: &[String],
    resize: bool,
    out: &Path,
) -> LoopTable {
    let mut result = Vec::new();
    let mut commands = Vec::new();
    for name in sequences {
        let dir = out.join(name);
        let mut opts = LoopCloseOptions::new(checkpoint, root, name.as_str(), &dir);
        opts.cov = CovarianceMode::Network;
        opts.resize = resize;
        // The paper adds its detector's loops as edges without testing them
        // against the odometry; the test is reported, not applied.
        opts.odometry_gate = false;
        commands.push(format!(
            "uvo loopclose --checkpoint {} --data {} --sequence {name} --out {} --cov network --no-odometry-gate{}",
            checkpoint.display(),
            root.display(),
            dir.display(),
            if resize { " --resize" } else { "" }
        ));
        eprintln!("uvo reproduce: loop closure on sequence {name}");
        let t = std::time::Instant::now();
        let r = run(gpu, &opts);
        let seconds = t.elapsed().as_secs_f64();
        result.push(match r {
            Ok(o) => LoopSequence {
                sequence: name.clone(),
                rows: o
                    .rows
                    .iter()
                    .map(|r| LoopRow {
                        label: r.label.clone(),
                        unaligned_t_pct: r.unaligned_t_pct,
                        unaligned_r_deg_per_100m: r.unaligned_r_deg_per_100m,
                        aligned_t_pct: r.aligned_t_pct,
                        aligned_r_deg_per_100m: r.aligned_r_deg_per_100m,
                    })
                    .collect(),
                detector: Some(Detector {
                    candidates: o.detector.candidates,
                    accepted: o.detector.accepted,
                    consistent: o.consistent(),
                    true_revisits: o.detector.true_revisits,
                    precision: o.detector.precision,
                    recall: o.detector.recall,
                }),
                trajectory: Some(o.trajectory),
                seconds,
                error: None,
            },
            Err(e) => LoopSequence {
                sequence: name.clone(),
                rows: vec![],
                detector: None,
                trajectory: None,
                seconds,
                error: Some(format!("{e:#}")),
            },
        });
    }
    LoopTable {
        seed,
        checkpoint: checkpoint.to_path_buf(),
        sequences: result,
        commands,
    }
}

fn show(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "-".into()
    }
}

impl LoopTable {
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        for q in &self.sequences {
            let _ = writeln!(s, "Sequence {} ({:.1} s):\n", q.sequence, q.seconds);
            if let Some(e) = &q.error {
                let _ = writeln!(s, "**Loop closure failed:** {e}\n");
                continue;
            }
            if q.rows.is_empty() {
                let _ = writeln!(s, "No ground truth for this sequence: no table.\n");
            } else {
                let _ = writeln!(s, "| | unaligned t (%) | unaligned r (deg/100 m) | aligned t (%) | aligned r (deg/100 m) |");
                let _ = writeln!(s, "| --- | --- | --- | --- | --- |");
                for r in &q.rows {
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | {} | {} |",
                        r.label,
                        show(r.unaligned_t_pct),
                        show(r.unaligned_r_deg_per_100m),
                        show(r.aligned_t_pct),
                        show(r.aligned_r_deg_per_100m)
                    );
                }
                let _ = writeln!(s);
            }
            if let Some(d) = &q.detector {
                let _ = writeln!(
                    s,
                    "Loop detector: {} candidates, {} accepted as edges (as in the paper, not tested against the odometry; {} of them within the chi-square(6) 0.99 gate of `uvo loopclose` without `--no-odometry-gate`), {} ground-truth revisit frames; precision {}, recall {}.\n",
                    d.candidates,
                    d.accepted,
                    d.consistent,
                    d.true_revisits,
                    show(d.precision),
                    show(d.recall)
                );
            }
        }
        s
    }
}
