//! `OUT/NN_loops.txt`: the accepted loop edges, one a line:
//! `i j` (earlier and later frame), the 12 numbers of the network's pose
//! `P_i^-1 P_j` (`[R | t]` row-major, as KITTI pose lines), the 21 numbers of
//! its covariance (upper triangle, row-major, `[rho; phi]`, left perturbation,
//! as `uvo infer` writes covariances) and the squared Mahalanobis distance of
//! the gate. Lines starting with `#` are comments.

use super::edges::LoopEdge;
use crate::files::write_atomic;
use crate::lie::c_format::format_c_exp;
use crate::lie::covariance_file::{from_upper_triangle, upper_triangle};
use crate::lie::pose_file::{parse_numbers, POSE_DIGITS};
use crate::lie::Pose;
use anyhow::{bail, Context, Result};
use std::path::Path;

const HEADER: &str = "# i j pose(12: [R|t] row-major, P_i^-1 P_j) covariance(21: upper triangle, [rho; phi]) mahalanobis^2\n";
const FIELDS: usize = 2 + 12 + 21 + 1;

pub fn format_loops(loops: &[(LoopEdge, f64)]) -> String {
    let mut s = String::from(HEADER);
    for (l, d2) in loops {
        let mut parts = vec![l.i.to_string(), l.j.to_string()];
        parts.extend(
            l.pose
                .to_kitti_row()
                .iter()
                .map(|v| format_c_exp(*v, POSE_DIGITS)),
        );
        parts.extend(
            upper_triangle(&l.covariance)
                .iter()
                .map(|v| format!("{v:.9e}")),
        );
        parts.push(format!("{d2:.6e}"));
        s.push_str(&parts.join(" "));
        s.push('\n');
    }
    s
}

pub fn write_loops(path: &Path, loops: &[(LoopEdge, f64)]) -> Result<()> {
    write_atomic(path, format_loops(loops).as_bytes())
}

/// Reads a loop file back; errors name the file and line.
pub fn read_loops(path: &Path) -> Result<Vec<(LoopEdge, f64)>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let v = parse_numbers(trimmed, path, n + 1)?;
        if v.len() != FIELDS {
            bail!("{}:{}: expected {FIELDS} numbers (i j, 12 pose, 21 covariance, mahalanobis^2), found {}", path.display(), n + 1, v.len());
        }
        let frame = |x: f64| (x >= 0.0 && x.fract() == 0.0).then_some(x as usize);
        let (Some(i), Some(j)) = (frame(v[0]), frame(v[1])) else {
            bail!(
                "{}:{}: frames must be whole non-negative numbers, got {} {}",
                path.display(),
                n + 1,
                v[0],
                v[1]
            );
        };
        if i >= j {
            bail!(
                "{}:{}: loop {i} -> {j}: the first frame must be the earlier one",
                path.display(),
                n + 1
            );
        }
        let row: [f64; 12] = v[2..14].try_into().expect("length checked");
        let edge = LoopEdge {
            i,
            j,
            pose: Pose::from_kitti_row(&row),
            covariance: from_upper_triangle(&v[14..35]),
        };
        out.push((edge, v[35]));
    }
    Ok(out)
}
