//! Precision and recall of loop candidates against ground-truth revisits
//! (`sequences/NN/loops.txt` of `uvo synth --loops`: frame j, earlier frame i,
//! distance m; every frame j that has an earlier place within the radius is
//! listed once).

use crate::lie::Pose;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectionScore {
    pub detections: usize,
    pub correct: usize,
    pub revisits: usize,
    pub found: usize,
    pub precision: f64,
    pub recall: f64,
}

/// A candidate (j, i) is correct when the two cameras are within `radius`
/// metres horizontally (x, z) and at least `min_gap` frames apart (the
/// definition the ground truth uses); recall is the share of listed revisit
/// frames j that received a correct candidate.
pub fn score(
    candidates: &[(usize, usize)],
    revisits: &[(usize, usize, f64)],
    poses: &[Pose],
    radius: f64,
    min_gap: usize,
) -> DetectionScore {
    let close = |j: usize, i: usize| {
        let (a, b) = (&poses[j].t, &poses[i].t);
        i + min_gap <= j && ((a.x - b.x).powi(2) + (a.z - b.z).powi(2)).sqrt() <= radius
    };
    let correct_queries: std::collections::BTreeSet<usize> = candidates
        .iter()
        .filter(|&&(j, i)| j < poses.len() && i < poses.len() && close(j, i))
        .map(|&(j, _)| j)
        .collect();
    let correct = candidates
        .iter()
        .filter(|&&(j, i)| j < poses.len() && i < poses.len() && close(j, i))
        .count();
    let found = revisits
        .iter()
        .filter(|(j, _, _)| correct_queries.contains(j))
        .count();
    let detections = candidates.len();
    DetectionScore {
        detections,
        correct,
        revisits: revisits.len(),
        found,
        precision: if detections == 0 {
            1.0
        } else {
            correct as f64 / detections as f64
        },
        recall: if revisits.is_empty() {
            1.0
        } else {
            found as f64 / revisits.len() as f64
        },
    }
}

/// Reads `loops.txt`: `j i distance` a line; errors name the file and line.
pub fn read_revisits(path: &std::path::Path) -> anyhow::Result<Vec<(usize, usize, f64)>> {
    use anyhow::{bail, Context};
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        let parsed = (f.len() == 3).then(|| {
            (
                f[0].parse::<usize>(),
                f[1].parse::<usize>(),
                f[2].parse::<f64>(),
            )
        });
        match parsed {
            Some((Ok(j), Ok(i), Ok(d))) if d.is_finite() && i < j => out.push((j, i, d)),
            _ => bail!(
                "{}:{}: expected `j i distance` with i < j, got `{line}`",
                path.display(),
                n + 1
            ),
        }
    }
    Ok(out)
}
