//! The pose graph of a sequence: one vertex per frame (initialised with the
//! odometry, frame 0 fixed), one edge per odometry step and one per accepted
//! loop, each weighted by the network's covariance or by one fixed covariance.
//!
//! A measurement `Z` with a left covariance `Sigma` (`Z = exp(eps^) T`) enters
//! the solver's residual `e = log(Z^-1 T_i^-1 T_j)` as
//! `Z^-1 T = exp((-Ad(Z^-1) eps)^)` (to first order), so the edge information
//! is `(Ad(Z^-1) Sigma Ad(Z^-1)^T)^-1 = Ad(Z)^T Sigma^-1 Ad(Z)`.

use crate::lie::pose_file::chain;
use crate::lie::Pose;
use crate::posegraph::graph::information_problem;
use crate::posegraph::{Edge, PoseGraph};
use anyhow::{bail, Result};
use nalgebra::Matrix6;

/// A verified loop between the earlier frame `i` and the later frame `j`:
/// the network's pose `P_i^-1 P_j` for the image pair and its covariance.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopEdge {
    pub i: usize,
    pub j: usize,
    pub pose: Pose,
    pub covariance: Matrix6<f64>,
}

/// How the edges are weighted.
#[derive(Clone, Copy, Debug, PartialEq)]
// Copy matters more than size here: a solve passes its weighting a few times.
#[allow(clippy::large_enum_variant)]
pub enum EdgeWeights {
    /// Each edge by its own network covariance.
    Network,
    /// Every edge by this one covariance.
    Fixed(Matrix6<f64>),
}

/// The information on the solver's residual of a measurement `z` whose left
/// covariance is `sigma`; `None` when `sigma` cannot be inverted.
pub fn information_of(z: &Pose, sigma: &Matrix6<f64>) -> Option<Matrix6<f64>> {
    let precision = sigma.try_inverse()?;
    let ad = z.adjoint();
    let info = ad.transpose() * precision * ad;
    Some(0.5 * (info + info.transpose()))
}

/// The fixed covariance of the uncertainty-less solution: the diagonal of the
/// mean network step covariance over the sequence.
pub fn fixed_covariance(step_covs: &[Matrix6<f64>]) -> Matrix6<f64> {
    let n = step_covs.len().max(1) as f64;
    let mean: Matrix6<f64> = step_covs.iter().sum::<Matrix6<f64>>() / n;
    Matrix6::from_diagonal(&mean.diagonal())
}

fn edge(
    from: usize,
    to: usize,
    z: &Pose,
    sigma: &Matrix6<f64>,
    what: &dyn Fn() -> String,
) -> Result<Edge> {
    let information = match information_of(z, sigma) {
        Some(info) if info.iter().all(|v| v.is_finite()) => info,
        _ => bail!(
            "{}: covariance cannot be inverted (diagonal {:?})",
            what(),
            sigma.diagonal().as_slice()
        ),
    };
    if let Some(why) = information_problem(&information) {
        bail!("{}: {why}", what());
    }
    Ok(Edge {
        from,
        to,
        measurement: *z,
        information,
        line: 0,
    })
}

/// The graph over `steps.len() + 1` frames. `steps[k]` (frame k -> k+1) has covariance `step_covs[k]`.
pub fn build_graph(
    steps: &[Pose],
    step_covs: &[Matrix6<f64>],
    loops: &[LoopEdge],
    weights: EdgeWeights,
) -> Result<PoseGraph> {
    if steps.len() != step_covs.len() {
        bail!(
            "{} odometry steps but {} step covariances",
            steps.len(),
            step_covs.len()
        );
    }
    let frames = steps.len() + 1;
    let weight = |own: &Matrix6<f64>| match weights {
        EdgeWeights::Network => *own,
        EdgeWeights::Fixed(c) => c,
    };
    let mut edges = Vec::with_capacity(steps.len() + loops.len());
    for (k, (z, c)) in steps.iter().zip(step_covs).enumerate() {
        edges.push(edge(k, k + 1, z, &weight(c), &|| {
            format!("odometry step {} (frame {k} -> {})", k + 1, k + 1)
        })?);
    }
    for l in loops {
        if !(l.i < l.j && l.j < frames) {
            bail!(
                "loop {} -> {} does not join two frames of the {frames}-frame sequence in order",
                l.i,
                l.j
            );
        }
        edges.push(edge(l.i, l.j, &l.pose, &weight(&l.covariance), &|| {
            format!("loop {} -> {}", l.i, l.j)
        })?);
    }
    let mut fixed = vec![false; frames];
    fixed[0] = true;
    Ok(PoseGraph {
        ids: (0..frames as i64).collect(),
        poses: chain(steps),
        fixed,
        edges,
    })
}
