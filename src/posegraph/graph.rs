//! The SE(3) pose graph the solver works on, built from g2o records with every
//! check a user's file needs: ids, quaternions, information, gauge.

use anyhow::{bail, Result};
use nalgebra::Matrix6;
use std::collections::HashMap;
use std::path::Path;

use super::connectivity::unanchored_component;
use super::g2o::{EdgeRecord, FixRecord, G2oFile, VertexRecord, VERTEX_TAG};
use super::information::{
    g2o_information, g2o_information_matrix, numbers_from_pose, pose_from_numbers,
    tangent_information, upper_triangle, InfoConvention,
};
use crate::lie::Pose;

/// A relative-pose measurement `Z ~ T_from^-1 T_to`, information on `[rho; phi]`
/// of the residual `log(Z^-1 T_from^-1 T_to)`.
#[derive(Clone, Debug)]
pub struct Edge {
    pub from: usize,
    pub to: usize,
    pub measurement: Pose,
    pub information: Matrix6<f64>,
    /// Line of the edge in its file (0 for graphs made in code).
    pub line: usize,
}

#[derive(Clone, Debug, Default)]
pub struct PoseGraph {
    /// The file's vertex ids, in file order; `poses[k]` belongs to `ids[k]`.
    pub ids: Vec<i64>,
    pub poses: Vec<Pose>,
    pub fixed: Vec<bool>,
    pub edges: Vec<Edge>,
}

/// The smallest eigenvalue an information matrix may have relative to its
/// largest before it counts as not positive definite.
const MIN_RELATIVE_EIGENVALUE: f64 = 1e-12;

/// The largest information eigenvalue accepted. Rounding alone leaves a
/// residual near 1e-16 of a pose's size, whose cost under information 1e100
/// is already 1e68; above it the cost reports rounding, not the graph
/// ("at a minimum" at a cost of 1e268 with information 1e300).
pub const MAX_INFORMATION: f64 = 1e100;

/// Why a symmetric matrix is not usable as an information matrix, if it is not.
pub fn information_problem(m: &Matrix6<f64>) -> Option<String> {
    let eig = m.symmetric_eigen().eigenvalues;
    let min = eig.min();
    let max = eig.max();
    if max > MAX_INFORMATION {
        return Some(format!(
            "information up to {max:.3e} exceeds {MAX_INFORMATION:.0e}, the largest accepted: \
             a standard deviation below 1e-50 that f64 poses cannot resolve, so the cost \
             would stay at the rounding of the poses times it; scale the information down"
        ));
    }
    if max <= 0.0 || min <= MIN_RELATIVE_EIGENVALUE * max {
        Some(format!(
            "information matrix is not positive definite (eigenvalues from {:.3e} to {:.3e})",
            min, max
        ))
    } else {
        None
    }
}

impl PoseGraph {
    /// Builds the graph. Without `FIX` lines the first vertex of the file is fixed.
    pub fn from_g2o(file: &G2oFile, path: &Path, convention: InfoConvention) -> Result<Self> {
        let p = path.display();
        let mut index_of: HashMap<i64, usize> = HashMap::with_capacity(file.vertices.len());
        let mut graph = PoseGraph::default();
        let mut vertex_line = Vec::with_capacity(file.vertices.len());
        for v in &file.vertices {
            if let Some(&k) = index_of.get(&v.id) {
                bail!(
                    "{}:{}: vertex id {} is already defined at line {}",
                    p,
                    v.line,
                    v.id,
                    vertex_line[k]
                );
            }
            let Some(pose) = pose_from_numbers(&v.pose) else {
                bail!(
                    "{}:{}: vertex {} has a zero (or overflowing) quaternion",
                    p,
                    v.line,
                    v.id
                );
            };
            index_of.insert(v.id, graph.ids.len());
            graph.ids.push(v.id);
            graph.poses.push(pose);
            vertex_line.push(v.line);
        }
        graph.fixed = vec![false; graph.ids.len()];
        for f in &file.fixed {
            let Some(&k) = index_of.get(&f.id) else {
                bail!(
                    "{}:{}: FIX names vertex {}, which no {} line defines",
                    p,
                    f.line,
                    f.id,
                    VERTEX_TAG
                );
            };
            graph.fixed[k] = true;
        }
        if file.fixed.is_empty() {
            graph.fixed[0] = true;
        }
        for e in &file.edges {
            let lookup = |id: i64| {
                index_of.get(&id).copied().ok_or_else(|| {
                    anyhow::anyhow!(
                        "{}:{}: edge refers to vertex {}, which no {} line defines",
                        p,
                        e.line,
                        id,
                        VERTEX_TAG
                    )
                })
            };
            let from = lookup(e.from)?;
            let to = lookup(e.to)?;
            if from == to {
                bail!("{}:{}: edge joins vertex {} to itself", p, e.line, e.from);
            }
            let Some(measurement) = pose_from_numbers(&e.measurement) else {
                bail!(
                    "{}:{}: edge {} -> {} has a zero (or overflowing) quaternion",
                    p,
                    e.line,
                    e.from,
                    e.to
                );
            };
            let omega = g2o_information_matrix(&e.information);
            if let Some(why) = information_problem(&omega) {
                bail!("{}:{}: edge {} -> {}: {}", p, e.line, e.from, e.to, why);
            }
            let information = tangent_information(&omega, convention);
            graph.edges.push(Edge {
                from,
                to,
                measurement,
                information,
                line: e.line,
            });
        }
        if let Some(k) = unanchored_component(&graph) {
            bail!(
                "{}:{}: vertex {} is not connected to any fixed vertex (the graph is disconnected): \
                 add edges to it or FIX a vertex of its part",
                p,
                vertex_line[k],
                graph.ids[k]
            );
        }
        Ok(graph)
    }

    /// Records for a graph made in code (vertex `ids`, FIX for fixed vertices).
    pub fn to_new_g2o(&self, convention: InfoConvention) -> G2oFile {
        let vertices = self
            .ids
            .iter()
            .zip(&self.poses)
            .map(|(&id, pose)| VertexRecord {
                id,
                pose: numbers_from_pose(pose),
                line: 0,
            })
            .collect();
        let fixed = self
            .ids
            .iter()
            .zip(&self.fixed)
            .filter(|(_, f)| **f)
            .map(|(&id, _)| FixRecord { id, line: 0 })
            .collect();
        let edges = self
            .edges
            .iter()
            .map(|e| EdgeRecord {
                from: self.ids[e.from],
                to: self.ids[e.to],
                measurement: numbers_from_pose(&e.measurement),
                information: upper_triangle(&g2o_information(&e.information, convention)),
                line: 0,
            })
            .collect();
        G2oFile {
            vertices,
            edges,
            fixed,
        }
    }

    /// The file's records with the vertices replaced by this graph's poses.
    pub fn to_g2o(&self, original: &G2oFile) -> G2oFile {
        let mut out = original.clone();
        for (v, pose) in out.vertices.iter_mut().zip(&self.poses) {
            v.pose = numbers_from_pose(pose);
        }
        out
    }
}
