//! The UVO loss alone on a compiled plan: what `uvo loss`, the Python
//! package's `uvo.loss` and the loss tests and benchmarks run (training runs
//! the same op inside the network's plan). Here, above the op, because it
//! records a graph.

use super::{Graph, Plan, PlanOptions, TensorId};
use crate::gpu::Gpu;
use crate::ops::uvo_loss::UvoLoss;
use anyhow::{bail, Result};
use std::sync::Arc;

/// The loss op alone on a compiled [`Plan`]: `outputs` and `gt_rel` are
/// the graph's inputs, and one step gives the loss, its parts and the
/// gradient w.r.t. the outputs.
pub struct LossEvaluator {
    pub loss_op: UvoLoss,
    plan: Plan,
    outputs: TensorId,
    gt_rel: TensorId,
    loss: TensorId,
    stats: TensorId,
}

/// What one run of a [`LossEvaluator`] gives back.
#[derive(Clone, Debug)]
pub struct LossValues {
    pub loss: f32,
    pub l_inc: f32,
    pub l_comp: f32,
    pub nonpd: u32,
    pub failed: u32,
    pub grad: Vec<f32>,
}

impl LossEvaluator {
    pub fn new(gpu: &Arc<Gpu>, loss_op: UvoLoss) -> Result<Self> {
        let (b, l) = (loss_op.batch, loss_op.steps);
        let mut g = Graph::new();
        let outputs = g.input("outputs", &[b, l, 12]);
        let gt_rel = g.input("gt_rel", &[b, l, 4, 4]);
        let parts = g.apply(loss_op.clone(), &[outputs, gt_rel])?;
        let (loss, stats) = (parts[0], parts[1]);
        let plan = g.compile(
            gpu,
            PlanOptions::gradients(loss)
                .input_gradients(&[outputs])
                .keep(&[stats]),
        )?;
        Ok(Self {
            loss_op,
            plan,
            outputs,
            gt_rel,
            loss,
            stats,
        })
    }

    /// The compiled plan (its dispatches, for benchmarks).
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Writes the inputs, runs forward and backward in one submit, reads the results.
    pub fn run(&self, outputs: &[f32], gt_rel: &[f32]) -> Result<LossValues> {
        if outputs.len() != self.loss_op.outputs_len() || gt_rel.len() != self.loss_op.gt_len() {
            bail!(
                "loss inputs: expected {} outputs and {} gt values, got {} and {}",
                self.loss_op.outputs_len(),
                self.loss_op.gt_len(),
                outputs.len(),
                gt_rel.len()
            );
        }
        let r = self.plan.step(
            &[(self.outputs, outputs), (self.gt_rel, gt_rel)],
            &[self.loss, self.stats],
        )?;
        let stats = &r[1];
        Ok(LossValues {
            loss: r[0][0],
            l_inc: stats[0],
            l_comp: stats[1],
            nonpd: stats[2] as u32,
            failed: stats[3] as u32,
            grad: self.plan.gradient(self.outputs)?,
        })
    }
}
