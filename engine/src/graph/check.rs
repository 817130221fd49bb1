//! Checking an [`Op`] against its f64 reference, for the authors of ops
//! outside `src/graph`: the GPU forward must match the reference, and the
//! GPU backward must match central finite differences of the reference.
//! The op runs inside a compiled plan, as it will in training.
//!
//! The scalar differentiated is `L = sum_j sum((out_j + r_j)^2)` with fixed
//! random `r_j`, so every output element gets a distinct, non-trivial
//! gradient.

use super::plan::PlanOptions;
use super::tape::{Graph, TensorId};
use crate::gpu::Gpu;
use crate::op::{Op, Shape};
use crate::tensor::numel;
use anyhow::{bail, ensure, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Runs `op` on `inputs` (shape, values; values are rounded to f32 first)
/// and compares with `reference` (f64 forward giving every output).
/// `tol` bounds `|gpu - ref| <= tol * (|ref| + rms(ref))` elementwise,
/// for outputs and gradients alike.
pub fn check_op(
    gpu: &Arc<Gpu>,
    op: impl Op + 'static,
    inputs: &[(Shape, Vec<f64>)],
    reference: impl Fn(&[Vec<f64>]) -> Vec<Vec<f64>>,
    tol: f64,
) -> Result<()> {
    let name = op.name();
    let values: Vec<Vec<f64>> = inputs
        .iter()
        .map(|(_, v)| v.iter().map(|&x| x as f32 as f64).collect())
        .collect();
    for (i, (shape, v)) in inputs.iter().enumerate() {
        ensure!(
            numel(shape) == v.len(),
            "{name}: input {i} has shape {shape:?} but {} values",
            v.len()
        );
    }
    let differentiable: Vec<bool> = (0..inputs.len())
        .map(|i| op.differentiable_input(i))
        .collect();

    let mut g = Graph::new();
    let ids: Vec<TensorId> = inputs
        .iter()
        .enumerate()
        .map(|(i, (shape, _))| {
            if differentiable[i] {
                g.parameter(&format!("in{i}"), shape)
            } else {
                g.input(&format!("in{i}"), shape)
            }
        })
        .collect();
    let outs = g.apply(op, &ids)?;
    let want_out = reference(&values);
    ensure!(
        want_out.len() == outs.len(),
        "{name}: reference gives {} outputs, op {}",
        want_out.len(),
        outs.len()
    );
    let offsets: Vec<Vec<f64>> = outs
        .iter()
        .enumerate()
        .map(|(j, &o)| {
            rand_vec(numel(g.shape(o)), 1000 + j as u64)
                .iter()
                .map(|&x| x as f32 as f64)
                .collect()
        })
        .collect();
    let mut terms = Vec::new();
    let mut offset_ids = Vec::new();
    for (j, &o) in outs.iter().enumerate() {
        let shape = g.shape(o).to_vec();
        let r = g.input(&format!("r{j}"), &shape);
        offset_ids.push(r);
        let shifted = g.add(o, r)?;
        terms.push(g.sum_squares(shifted)?);
    }
    let mut loss = terms[0];
    for &t in &terms[1..] {
        loss = g.add(loss, t)?;
    }
    let plan = g.compile(gpu, PlanOptions::gradients(loss).keep(&outs))?;
    for (id, v) in ids.iter().zip(&values) {
        plan.write(*id, &v.iter().map(|&x| x as f32).collect::<Vec<_>>())?;
    }
    for (id, r) in offset_ids.iter().zip(&offsets) {
        plan.write(*id, &r.iter().map(|&x| x as f32).collect::<Vec<_>>())?;
    }
    let got_out = plan.step(&[], &outs)?;
    for (j, (got, want)) in got_out.iter().zip(&want_out).enumerate() {
        compare(got, want, tol, &format!("{name}: output {j}"))?;
    }

    let ref_loss = |vals: &[Vec<f64>]| -> f64 {
        reference(vals)
            .iter()
            .zip(&offsets)
            .map(|(o, r)| o.iter().zip(r).map(|(o, r)| (o + r).powi(2)).sum::<f64>())
            .sum()
    };
    let h = 1e-6;
    for (i, &id) in ids.iter().enumerate() {
        if !differentiable[i] {
            continue;
        }
        let mut vals = values.clone();
        let numeric: Vec<f64> = (0..values[i].len())
            .map(|e| {
                vals[i][e] = values[i][e] + h;
                let up = ref_loss(&vals);
                vals[i][e] = values[i][e] - h;
                let down = ref_loss(&vals);
                vals[i][e] = values[i][e];
                (up - down) / (2.0 * h)
            })
            .collect();
        compare(
            &plan.gradient(id)?,
            &numeric,
            tol,
            &format!("{name}: gradient of input {i}"),
        )?;
    }
    Ok(())
}

fn compare(got: &[f32], want: &[f64], tol: f64, what: &str) -> Result<()> {
    ensure!(
        got.len() == want.len(),
        "{what}: {} values, reference has {}",
        got.len(),
        want.len()
    );
    let rms = (want.iter().map(|v| v * v).sum::<f64>() / want.len().max(1) as f64).sqrt();
    for (e, (g, w)) in got.iter().zip(want).enumerate() {
        if ((*g as f64) - w).abs() > tol * (w.abs() + rms) || !g.is_finite() {
            bail!("{what}[{e}]: GPU {g}, reference {w} (tolerance {tol} relative)");
        }
    }
    Ok(())
}

/// Uniform values in [-1, 1) from a seed.
pub fn rand_vec(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}
