//! The normal equations `H delta = -g` of a pose graph in faer's sparse
//! column storage (lower triangle), with the sparsity pattern and the place
//! of every 6x6 block worked out once, so that each iteration only adds
//! numbers into a fixed array and refactorises numerically.

use anyhow::{anyhow, Result};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Mat, Side};
use nalgebra::{Matrix6, Vector6};

use super::graph::PoseGraph;

/// Where one edge writes into the system.
#[derive(Clone, Copy, Debug)]
struct EdgeSlots {
    from: Option<usize>,
    to: Option<usize>,
    /// `(low, high, m)`: the off-diagonal block sits in block column `low`,
    /// as the `m`-th neighbour block below the diagonal.
    off_diagonal: Option<(usize, usize, usize)>,
}

pub struct NormalEquations {
    /// Free vertex index for each vertex (`None` when fixed).
    pub free_index: Vec<Option<usize>>,
    pub n_free: usize,
    col_ptr: Vec<usize>,
    edge_slots: Vec<EdgeSlots>,
    matrix: SparseColMat<usize, f64>,
    symbolic: SymbolicLlt<usize>,
    pub gradient: Vec<f64>,
}

impl NormalEquations {
    /// Lays out the pattern and runs the symbolic factorisation (with faer's
    /// fill-reducing ordering) once for this graph.
    pub fn new(graph: &PoseGraph) -> Result<Self> {
        let mut free_index = vec![None; graph.poses.len()];
        let mut n_free = 0;
        for (k, fixed) in graph.fixed.iter().enumerate() {
            if !fixed {
                free_index[k] = Some(n_free);
                n_free += 1;
            }
        }
        // Neighbours below the diagonal of each block column.
        let mut below: Vec<Vec<usize>> = vec![Vec::new(); n_free];
        for e in &graph.edges {
            if let (Some(a), Some(b)) = (free_index[e.from], free_index[e.to]) {
                let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                below[lo].push(hi);
            }
        }
        for list in &mut below {
            list.sort_unstable();
            list.dedup();
        }
        let n = 6 * n_free;
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for c in 0..n_free {
            for k in 0..6 {
                for a in k..6 {
                    row_idx.push(6 * c + a);
                }
                for &r in &below[c] {
                    for a in 0..6 {
                        row_idx.push(6 * r + a);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        let edge_slots = graph
            .edges
            .iter()
            .map(|e| {
                let from = free_index[e.from];
                let to = free_index[e.to];
                let off_diagonal = match (from, to) {
                    (Some(a), Some(b)) => {
                        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                        let m = below[lo].binary_search(&hi).expect("pattern holds every edge");
                        Some((lo, hi, m))
                    }
                    _ => None,
                };
                EdgeSlots { from, to, off_diagonal }
            })
            .collect();
        let nnz = row_idx.len();
        let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr.clone(), None, row_idx);
        let symbolic = SymbolicLlt::try_new(pattern.as_ref(), Side::Lower)
            .map_err(|e| anyhow!("sparse symbolic factorisation failed: {:?}", e))?;
        let matrix = SparseColMat::new(pattern, vec![0.0; nnz]);
        Ok(Self { free_index, n_free, col_ptr, edge_slots, matrix, symbolic, gradient: vec![0.0; n] })
    }

    pub fn dim(&self) -> usize {
        6 * self.n_free
    }

    pub fn clear(&mut self) {
        self.matrix.val_mut().iter_mut().for_each(|v| *v = 0.0);
        self.gradient.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Adds one edge with residual Jacobians `-J` (for `from`) and `J` (for `to`):
    /// `h = J^T W J` and `b = J^T W e` (both computed by the caller).
    pub fn add_edge(&mut self, edge: usize, h: &Matrix6<f64>, b: &Vector6<f64>) {
        let slots = self.edge_slots[edge];
        if let Some(f) = slots.from {
            self.add_diagonal_block(f, h);
            for a in 0..6 {
                self.gradient[6 * f + a] -= b[a];
            }
        }
        if let Some(t) = slots.to {
            self.add_diagonal_block(t, h);
            for a in 0..6 {
                self.gradient[6 * t + a] += b[a];
            }
        }
        if let Some((lo, _hi, m)) = slots.off_diagonal {
            // Block (hi, lo) = J_hi^T W J_lo = -h; h is symmetric, so the
            // transpose needs no care.
            let vals = self.matrix.val_mut();
            for k in 0..6 {
                let base = self.col_ptr[6 * lo + k] + (6 - k) + 6 * m;
                for a in 0..6 {
                    vals[base + a] -= h[(a, k)];
                }
            }
        }
    }

    fn add_diagonal_block(&mut self, c: usize, h: &Matrix6<f64>) {
        let vals = self.matrix.val_mut();
        for k in 0..6 {
            let base = self.col_ptr[6 * c + k];
            for a in k..6 {
                vals[base + (a - k)] += h[(a, k)];
            }
        }
    }

    /// The diagonal of `H`.
    pub fn diagonal(&self) -> Vec<f64> {
        let vals = self.matrix.val();
        (0..self.dim()).map(|j| vals[self.col_ptr[j]]).collect()
    }

    /// Solves `(H + diag(damping)) delta = -g`; `None` when the damped matrix
    /// is not positive definite (the caller raises the damping).
    pub fn solve_damped(&self, damping: &[f64]) -> Option<Vec<f64>> {
        let mut damped = self.matrix.clone();
        {
            let vals = damped.val_mut();
            for (j, d) in damping.iter().enumerate() {
                vals[self.col_ptr[j]] += d;
            }
        }
        let llt = Llt::try_new_with_symbolic(self.symbolic.clone(), damped.as_ref(), Side::Lower).ok()?;
        let n = self.dim();
        let mut rhs = Mat::<f64>::from_fn(n, 1, |i, _| -self.gradient[i]);
        llt.solve_in_place(rhs.as_mut());
        let delta: Vec<f64> = (0..n).map(|i| rhs[(i, 0)]).collect();
        if delta.iter().all(|v| v.is_finite()) {
            Some(delta)
        } else {
            None
        }
    }
}
