//! Levenberg-Marquardt on SE(3) with body-frame updates `T <- T exp(delta^)`
//! (why: [`super::residual`]), damping `H + lambda I` on Nielsen's gain-ratio
//! schedule (at most a tenfold decrease per accepted step); one symbolic
//! sparse Cholesky for the whole solve, one numeric factorisation per trial step.

use anyhow::Result;
use nalgebra::Vector6;
use std::time::{Duration, Instant};

use super::graph::PoseGraph;
use super::normal_equations::NormalEquations;
use super::residual::{edge_residual, edge_residual_and_jacobians, retract};
use super::robust::RobustKernel;
use crate::lie::Pose;

#[derive(Clone, Copy, Debug)]
pub struct SolverOptions {
    /// Most linearisations (outer iterations).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub relative_tolerance: f64,
    pub robust: RobustKernel,
    /// First damping `lambda` (GTSAM's default).
    pub initial_lambda: f64,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            relative_tolerance: 1e-10,
            robust: RobustKernel::default(),
            initial_lambda: 1e-5,
        }
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct SolveReport {
    /// `1/2 sum rho(e^T Lambda e)` before and after.
    pub initial_cost: f64,
    pub final_cost: f64,
    /// Linearisations done.
    pub iterations: usize,
    /// Trial steps that raised the cost and were undone.
    pub rejected_steps: usize,
    pub converged: bool,
    /// The solve failed: the damping grew without bound, or the cost is not finite.
    pub diverged: bool,
    pub stop_reason: String,
    #[serde(serialize_with = "seconds")]
    pub time: Duration,
}

fn seconds<S: serde::Serializer>(d: &Duration, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_f64(d.as_secs_f64())
}

/// `1/2 sum rho(e^T Lambda e)` over the edges at the given poses.
pub fn graph_cost(graph: &PoseGraph, poses: &[Pose], z_inv: &[Pose], robust: &RobustKernel) -> f64 {
    graph
        .edges
        .iter()
        .zip(z_inv)
        .map(|(e, zi)| {
            let r = edge_residual(&poses[e.from], &poses[e.to], zi);
            0.5 * robust.rho((e.information * r).dot(&r))
        })
        .sum()
}

/// Fills `system` with `H = sum J^T W J` and `g = sum J^T W e` at the current poses.
pub fn linearize(
    graph: &PoseGraph,
    z_inv: &[Pose],
    robust: &RobustKernel,
    system: &mut NormalEquations,
) {
    system.clear();
    for (k, (e, zi)) in graph.edges.iter().zip(z_inv).enumerate() {
        if system.free_index[e.from].is_none() && system.free_index[e.to].is_none() {
            continue;
        }
        let (r, j_from, j_to) =
            edge_residual_and_jacobians(&graph.poses[e.from], &graph.poses[e.to], zi);
        let s = (e.information * r).dot(&r);
        let w = e.information * robust.weight(s);
        system.add_edge(k, &w, &r, &j_from, &j_to);
    }
}

fn updated_poses(poses: &[Pose], free_index: &[Option<usize>], delta: &[f64]) -> Vec<Pose> {
    poses
        .iter()
        .zip(free_index)
        .map(|(p, f)| match f {
            Some(c) => {
                let d = Vector6::from_column_slice(&delta[6 * c..6 * c + 6]);
                retract(p, &d)
            }
            None => *p,
        })
        .collect()
}

/// Solves the graph in place and reports what happened.
pub fn optimize(graph: &mut PoseGraph, options: &SolverOptions) -> Result<SolveReport> {
    let start = Instant::now();
    let z_inv: Vec<Pose> = graph
        .edges
        .iter()
        .map(|e| e.measurement.inverse())
        .collect();
    let robust = options.robust;
    let initial_cost = graph_cost(graph, &graph.poses, &z_inv, &robust);
    let mut report = SolveReport {
        initial_cost,
        final_cost: initial_cost,
        iterations: 0,
        rejected_steps: 0,
        converged: false,
        diverged: false,
        stop_reason: String::new(),
        time: Duration::ZERO,
    };
    if graph.fixed.iter().all(|f| *f) || graph.edges.is_empty() {
        report.converged = true;
        report.stop_reason = "nothing to optimise".into();
        report.time = start.elapsed();
        return Ok(report);
    }
    let mut system = NormalEquations::new(graph)?;
    let mut cost = initial_cost;
    let mut lambda = options.initial_lambda;
    let mut nu = 2.0;
    'outer: while report.iterations < options.max_iterations {
        linearize(graph, &z_inv, &robust, &mut system);
        report.iterations += 1;
        loop {
            // Levenberg's damping `H + lambda I`: on sphere2500 it reaches
            // the optimum in fewer steps than Marquardt's `lambda diag(H)`,
            // which keeps holding back the strongly weighted rotations.
            let damping = vec![lambda; system.dim()];
            let Some(delta) = system.solve_damped(&damping) else {
                lambda *= nu;
                nu *= 2.0;
                report.rejected_steps += 1;
                if lambda > 1e20 {
                    report.stop_reason =
                        "damping grew without bound (the system stays singular)".into();
                    report.diverged = true;
                    break 'outer;
                }
                continue;
            };
            let candidate = updated_poses(&graph.poses, &system.free_index, &delta);
            let new_cost = graph_cost(graph, &candidate, &z_inv, &robust);
            // Reduction the damped quadratic model predicts: 1/2 delta^T (D delta - g).
            let predicted: f64 = 0.5
                * delta
                    .iter()
                    .zip(&damping)
                    .zip(&system.gradient)
                    .map(|((x, d), g)| x * (d * x - g))
                    .sum::<f64>();
            let actual = cost - new_cost;
            let max_step = delta.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if actual > 0.0 && new_cost.is_finite() {
                let ratio = if predicted > 0.0 {
                    actual / predicted
                } else {
                    1.0
                };
                graph.poses = candidate;
                let relative = actual / cost;
                cost = new_cost;
                lambda *= (1.0f64 / 10.0).max(1.0 - (2.0 * ratio - 1.0).powi(3));
                nu = 2.0;
                if relative < options.relative_tolerance {
                    report.converged = true;
                    report.stop_reason =
                        format!("relative cost decrease {:.2e} below tolerance", relative);
                    break 'outer;
                }
                if max_step < 1e-12 {
                    report.converged = true;
                    report.stop_reason = "step below 1e-12".into();
                    break 'outer;
                }
                break;
            }
            report.rejected_steps += 1;
            if max_step < 1e-12 || actual.abs() <= 1e-15 * cost.max(1e-300) {
                // The step no longer changes anything measurable: a minimum.
                report.converged = true;
                report.stop_reason = "no further decrease possible (at a minimum)".into();
                break 'outer;
            }
            lambda *= nu;
            nu *= 2.0;
            if lambda > 1e20 {
                report.stop_reason = "damping grew without bound (no step lowers the cost)".into();
                report.diverged = true;
                break 'outer;
            }
        }
    }
    if report.stop_reason.is_empty() {
        report.stop_reason = format!("reached the iteration limit ({})", options.max_iterations);
    }
    report.final_cost = cost;
    report.diverged |= !cost.is_finite();
    report.time = start.elapsed();
    Ok(report)
}
