//! The normal equations `H delta = -g` of a pose graph in faer's sparse
//! column storage (lower triangle), with the sparsity pattern and the place
//! of every 6x6 block worked out once, so that each iteration only adds
//! numbers into a fixed array and refactorises numerically.

use anyhow::{anyhow, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::perm::PermRef;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Conj, Mat, Side};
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
    /// `H` (lower triangle).
    matrix: SparseColMat<usize, f64>,
    /// `H` plus the damping of the current trial step.
    damped: SparseColMat<usize, f64>,
    symbolic: SymbolicCholesky<usize>,
    /// Numeric factor and workspaces, kept across iterations.
    factor: Vec<f64>,
    factor_workspace: MemBuffer,
    solve_workspace: MemBuffer,
    pub gradient: Vec<f64>,
}

/// A fill-reducing ordering of the 6x6 blocks (AMD on the vertex graph, which
/// is 36 times smaller than the scalar pattern), expanded to scalars so that
/// each pose's six unknowns stay together.
fn block_ordering(n_blocks: usize, below: &[Vec<usize>]) -> Result<(Vec<usize>, Vec<usize>)> {
    let mut col_ptr = Vec::with_capacity(n_blocks + 1);
    let mut row_idx = Vec::new();
    col_ptr.push(0);
    for (c, list) in below.iter().enumerate() {
        row_idx.push(c);
        row_idx.extend_from_slice(list);
        col_ptr.push(row_idx.len());
    }
    let nnz = row_idx.len();
    let pattern = SymbolicSparseColMat::new_checked(n_blocks, n_blocks, col_ptr, None, row_idx);
    let mut perm = vec![0usize; n_blocks];
    let mut perm_inv = vec![0usize; n_blocks];
    let mut buf = MemBuffer::try_new(amd::order_scratch::<usize>(n_blocks, nnz))
        .map_err(|_| anyhow!("out of memory for the ordering"))?;
    amd::order(
        &mut perm,
        &mut perm_inv,
        pattern.as_ref(),
        Default::default(),
        MemStack::new(&mut buf),
    )
    .map_err(|e| anyhow!("fill-reducing ordering failed: {:?}", e))?;
    let fwd = (0..6 * n_blocks).map(|i| 6 * perm[i / 6] + i % 6).collect();
    let inv = (0..6 * n_blocks)
        .map(|i| 6 * perm_inv[i / 6] + i % 6)
        .collect();
    Ok((fwd, inv))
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
                        let m = below[lo]
                            .binary_search(&hi)
                            .expect("pattern holds every edge");
                        Some((lo, hi, m))
                    }
                    _ => None,
                };
                EdgeSlots {
                    from,
                    to,
                    off_diagonal,
                }
            })
            .collect();
        let nnz = row_idx.len();
        let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr.clone(), None, row_idx);
        let (fwd, inv) = block_ordering(n_free, &below)?;
        let ordering = SymmetricOrdering::Custom(PermRef::new_checked(&fwd, &inv, n));
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            ordering,
            Default::default(),
        )
        .map_err(|e| anyhow!("sparse symbolic factorisation failed: {:?}", e))?;
        let par = faer::get_global_parallelism();
        let factor_workspace = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|_| anyhow!("out of memory for the factorisation workspace"))?;
        let solve_workspace = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, par))
            .map_err(|_| anyhow!("out of memory for the solve workspace"))?;
        let factor = vec![0.0; symbolic.len_val()];
        let matrix = SparseColMat::new(pattern.clone(), vec![0.0; nnz]);
        let damped = SparseColMat::new(pattern, vec![0.0; nnz]);
        Ok(Self {
            free_index,
            n_free,
            col_ptr,
            edge_slots,
            matrix,
            damped,
            symbolic,
            factor,
            factor_workspace,
            solve_workspace,
            gradient: vec![0.0; n],
        })
    }

    pub fn dim(&self) -> usize {
        6 * self.n_free
    }

    pub fn clear(&mut self) {
        self.matrix.val_mut().iter_mut().for_each(|v| *v = 0.0);
        self.gradient.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Adds one edge whose residual `e` (weight `W`) has Jacobians `j_from`
    /// and `j_to`: `J^T W J` into the blocks and `J^T W e` into the gradient.
    pub fn add_edge(
        &mut self,
        edge: usize,
        w: &Matrix6<f64>,
        e: &Vector6<f64>,
        j_from: &Matrix6<f64>,
        j_to: &Matrix6<f64>,
    ) {
        let slots = self.edge_slots[edge];
        let wt_from = j_from.transpose() * w;
        let wt_to = j_to.transpose() * w;
        if let Some(f) = slots.from {
            self.add_diagonal_block(f, &(wt_from * j_from));
            let b = wt_from * e;
            for a in 0..6 {
                self.gradient[6 * f + a] += b[a];
            }
        }
        if let Some(t) = slots.to {
            self.add_diagonal_block(t, &(wt_to * j_to));
            let b = wt_to * e;
            for a in 0..6 {
                self.gradient[6 * t + a] += b[a];
            }
        }
        if let Some((lo, hi, m)) = slots.off_diagonal {
            // Block (row hi, column lo) = J_hi^T W J_lo.
            let block = if Some(hi) == slots.to {
                wt_to * j_from
            } else {
                wt_from * j_to
            };
            let vals = self.matrix.val_mut();
            for k in 0..6 {
                let base = self.col_ptr[6 * lo + k] + (6 - k) + 6 * m;
                for a in 0..6 {
                    vals[base + a] += block[(a, k)];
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

    /// Solves `(H + diag(damping)) delta = -g`; `None` when the damped matrix
    /// is not positive definite (the caller raises the damping).
    pub fn solve_damped(&mut self, damping: &[f64]) -> Option<Vec<f64>> {
        {
            let vals = self.damped.val_mut();
            vals.copy_from_slice(self.matrix.val());
            for (j, d) in damping.iter().enumerate() {
                vals[self.col_ptr[j]] += d;
            }
        }
        let par = faer::get_global_parallelism();
        self.symbolic
            .factorize_numeric_llt::<f64>(
                &mut self.factor,
                self.damped.as_ref(),
                Side::Lower,
                Default::default(),
                par,
                MemStack::new(&mut self.factor_workspace),
                Default::default(),
            )
            .ok()?;
        let n = self.dim();
        let mut rhs = Mat::<f64>::from_fn(n, 1, |i, _| -self.gradient[i]);
        LltRef::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
            Conj::No,
            rhs.as_mut(),
            par,
            MemStack::new(&mut self.solve_workspace),
        );
        let delta: Vec<f64> = (0..n).map(|i| rhs[(i, 0)]).collect();
        if delta.iter().all(|v| v.is_finite()) {
            Some(delta)
        } else {
            None
        }
    }
}
