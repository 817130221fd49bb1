//! A model's tape compiled into one [`graph::Plan`](crate::graph::Plan),
//! with what the odometry network and the flow network both keep around
//! it: the parameters in checkpoint order, the batch-norm running
//! statistics (GPU buffers outside the graph that follow every optimizer
//! update), the optimizer's state for checkpoints, and the layer each
//! dispatch belongs to (for profiles).

use super::checkpoint::{Checkpoint, OptimizerState};
use super::layers::BatchNorm;
use super::params::{HostTensor, Parameters};
use crate::gpu::Gpu;
use crate::graph::{Graph, MemoryReport, Part, Phase, Plan, PlanOptions, StepResults, TensorId};
use crate::ops::batch_norm::{self, BatchNormShape};
use crate::ops::optim::{Optimizer, OptimizerSettings, SCALAR_SKIPPED};
use crate::tensor::Tensor;
use anyhow::{bail, Context, Result};
use std::cell::Cell;
use std::collections::HashSet;
use std::sync::Arc;

pub struct CompiledModel {
    gpu: Arc<Gpu>,
    pub plan: Plan,
    /// Parameters in checkpoint order, with their names.
    params: Vec<(String, TensorId)>,
    shapes: Vec<Vec<usize>>,
    /// Running statistics `[2, C]` (mean, variance) per batch-normalised
    /// layer, with the shape of its batch.
    running: Vec<(Tensor, BatchNormShape)>,
    batches_tracked: Cell<u64>,
    /// The plan records a backward (from a loss or a seeded output).
    backward: bool,
    /// The layer of each dispatch of the plan (`encoder.conv1`, `lstm.l0`;
    /// empty for ops without parameters and for the optimizer).
    layers: Vec<String>,
}

impl CompiledModel {
    /// Compiles `graph` with `options` (plus `optimizer`, if any) and, for a
    /// graph with batch norm (`bn_stats`: the batch statistics `[2, C]` of
    /// each normalised layer), the running statistics: updated after every
    /// optimizer step that was not skipped.
    pub fn compile(
        gpu: &Arc<Gpu>,
        graph: &Graph,
        params: Vec<(String, TensorId)>,
        bn_stats: &[TensorId],
        mut options: PlanOptions,
        optimizer: Option<OptimizerSettings>,
    ) -> Result<Self> {
        check_sizes(gpu, graph)?;
        let backward = options.loss.is_some() || options.seed.is_some();
        let mut running = Vec::new();
        for t in bn_stats {
            // stats [2, C]; the op that wrote them reads the conv output [N, C, H, W].
            let c = [graph.shape(*t)[1]];
            let node = graph
                .nodes()
                .iter()
                .find(|n| n.outputs.contains(t))
                .context("batch norm stats without their op")?;
            let shape = BatchNorm::shape(&[graph.shape(node.inputs[0]), &c, &c])?;
            running.push((Tensor::zeros(gpu, "bn.running", &[2, c[0]]), shape));
        }
        // The running statistics' update reads the batch statistics after the
        // step, and a refresh of the running statistics reads them after a forward.
        options = options.keep(bn_stats);
        if let Some(settings) = optimizer {
            options = options.with_optimizer(settings);
        }
        let mut plan = graph.compile(gpu, options)?;
        if let Some(opt) = plan.optimizer().and_then(|o| o.get::<Optimizer>()) {
            let scalars = opt.scalars_buffer().clone();
            let mut updates = Vec::new();
            for ((r, shape), stats) in running.iter().zip(bn_stats) {
                let stats = plan.buffer(*stats).context("kept batch statistics")?;
                updates.push(
                    batch_norm::running_update(gpu, shape, stats, &r.buffer, &scalars)
                        .context("batch norm in training")?,
                );
            }
            plan.append_after_update(updates);
        }
        let param_set: HashSet<TensorId> = graph.parameters().into_iter().collect();
        let layers = plan
            .dispatch_origins()
            .iter()
            .map(|o| match o.node {
                Some(n) if o.phase != Phase::Optimizer => {
                    layer_of(graph, &param_set, &graph.nodes()[n].inputs)
                }
                _ => String::new(),
            })
            .collect();
        let shapes = params
            .iter()
            .map(|(_, t)| graph.shape(*t).to_vec())
            .collect();
        Ok(Self {
            gpu: gpu.clone(),
            plan,
            params,
            shapes,
            running,
            batches_tracked: Cell::new(0),
            backward,
            layers,
        })
    }

    pub fn param_names(&self) -> Vec<String> {
        self.params.iter().map(|(n, _)| n.clone()).collect()
    }

    /// Uploads `tensors`, one per parameter in checkpoint order.
    pub fn write_params(&self, tensors: &[HostTensor]) -> Result<()> {
        if tensors.len() != self.params.len() {
            bail!(
                "{} parameter tensors for a network of {}",
                tensors.len(),
                self.params.len()
            );
        }
        for (((name, t), shape), host) in self.params.iter().zip(&self.shapes).zip(tensors) {
            if &host.shape != shape {
                bail!(
                    "parameter {name}: shape {:?}, the network's {shape:?}",
                    host.shape
                );
            }
            self.plan
                .write(*t, &host.data)
                .with_context(|| format!("parameter {name}"))?;
        }
        Ok(())
    }

    /// The parameters as on the GPU now, in checkpoint order.
    pub fn read_params(&self) -> Result<Vec<HostTensor>> {
        self.read_each(|t| self.plan.read(t))
    }

    /// The gradients of the last backward, one per parameter.
    pub fn read_gradients(&self) -> Result<Vec<HostTensor>> {
        self.read_each(|t| self.plan.gradient(t))
    }

    fn read_each(&self, pick: impl Fn(TensorId) -> Result<Vec<f32>>) -> Result<Vec<HostTensor>> {
        self.params
            .iter()
            .zip(&self.shapes)
            .map(|((name, t), shape)| {
                let data = pick(*t).with_context(|| format!("reading {name}"))?;
                Ok(HostTensor::new(shape.clone(), data))
            })
            .collect()
    }

    /// Number of batch-normalised layers (with running statistics).
    pub fn running_layers(&self) -> usize {
        self.running.len()
    }

    /// Writes the running statistics: `buffers` holds mean then variance
    /// per layer (`names` for messages, same order).
    pub fn write_running(&self, names: &[String], buffers: &[HostTensor]) -> Result<()> {
        if buffers.len() < 2 * self.running.len() {
            bail!(
                "{} running-statistics buffers for {} batch-normalised layers",
                buffers.len(),
                self.running.len()
            );
        }
        for (i, (running, _)) in self.running.iter().enumerate() {
            let mut data = buffers[2 * i].data.clone();
            data.extend_from_slice(&buffers[2 * i + 1].data);
            let name = names
                .get(2 * i)
                .map_or("running statistics", |n| n.as_str());
            running
                .write(&self.gpu, &data)
                .with_context(|| format!("buffer {name}"))?;
        }
        Ok(())
    }

    /// The running statistics, mean then variance per layer.
    pub fn read_running(&self) -> Result<Vec<HostTensor>> {
        let mut out = Vec::with_capacity(2 * self.running.len());
        for (running, shape) in &self.running {
            let data = running.download(&self.gpu)?;
            let (mean, var) = data.split_at(shape.channels);
            out.push(HostTensor::new(vec![shape.channels], mean.to_vec()));
            out.push(HostTensor::new(vec![shape.channels], var.to_vec()));
        }
        Ok(out)
    }

    /// Values each batch-normalised layer's batch statistics are taken over
    /// (N * H * W), per layer.
    pub fn batch_statistics_counts(&self) -> Vec<usize> {
        self.running.iter().map(|(_, s)| s.count()).collect()
    }

    pub fn batches_tracked(&self) -> u64 {
        self.batches_tracked.get()
    }

    pub fn set_batches_tracked(&self, n: u64) {
        self.batches_tracked.set(n);
    }

    pub fn optimizer(&self) -> Option<&Optimizer> {
        self.plan.optimizer().and_then(|o| o.get::<Optimizer>())
    }

    pub fn optimizer_state(&self) -> Result<Option<OptimizerState>> {
        self.optimizer().map(|o| o.state(&self.gpu)).transpose()
    }

    /// Restores the optimizer's state, if this model has an optimizer.
    pub fn load_optimizer_state(&self, state: &OptimizerState) -> Result<()> {
        match self.optimizer() {
            Some(o) => o.load_state(&self.gpu, state),
            None => Ok(()),
        }
    }

    /// Whether the plan records a backward.
    pub fn has_backward(&self) -> bool {
        self.backward
    }

    /// Runs the forward only (of a plan with a backward: no gradient, no update).
    pub fn forward(&self) -> Result<()> {
        self.run(Part::Forward, &[]).map(|_| ())
    }

    /// After [`CompiledModel::forward`]: the backward, and the update with an optimizer.
    pub fn backward(&self) -> Result<()> {
        if !self.backward {
            bail!("the network was built without a backward");
        }
        self.run(Part::AfterForward, &[]).map(|_| ())
    }

    /// The gradients of the last backward, one per parameter in checkpoint order.
    pub fn gradients(&self) -> Result<Vec<HostTensor>> {
        if !self.backward {
            bail!("the network was built without a backward");
        }
        self.read_gradients()
    }

    /// `params` (read from this model) with the optimizer's state, if any.
    pub fn checkpoint(&self, params: Parameters) -> Result<Checkpoint> {
        Ok(Checkpoint {
            params,
            optimizer: self.optimizer_state()?,
            recalibration: None,
        })
    }

    /// The optimizer state of a checkpoint whose parameters were just
    /// written, where both the checkpoint and this model have one.
    pub fn load_checkpoint_state(&self, ck: &Checkpoint) -> Result<()> {
        match &ck.optimizer {
            Some(state) => self.load_optimizer_state(state),
            None => Ok(()),
        }
    }

    /// Device bytes of the compiled step.
    pub fn memory(&self) -> MemoryReport {
        self.plan.memory()
    }

    /// Runs `part` of the step in one submit and reads `read` back with the
    /// optimizer's scalars in one readback; a part that holds the update,
    /// where the update was not skipped, counts a batch for the running
    /// statistics.
    pub fn run(&self, part: Part, read: &[TensorId]) -> Result<StepResults> {
        let results = self.plan.step_part(part, &[], read)?;
        let applied = matches!(part, Part::Whole | Part::AfterForward)
            && results
                .optimizer
                .get(SCALAR_SKIPPED)
                .is_some_and(|&s| s == 0.0);
        if applied && !self.running.is_empty() {
            self.batches_tracked.set(self.batches_tracked.get() + 1);
        }
        Ok(results)
    }

    /// The layer of each dispatch of the plan (same order and length).
    pub fn dispatch_layers(&self) -> &[String] {
        &self.layers
    }
}

/// The layer a node belongs to: its first parameter without the last name
/// part (`encoder.conv1.weight` -> `encoder.conv1`, `lstm.weight_ih_l0` ->
/// `lstm.l0`); empty for ops without parameters.
fn layer_of(graph: &Graph, parameters: &HashSet<TensorId>, inputs: &[TensorId]) -> String {
    let Some(t) = inputs.iter().find(|t| parameters.contains(t)) else {
        return String::new();
    };
    let name = &graph.info(*t).name;
    match name.rsplit_once('.') {
        // PyTorch's LSTM names its layers in the last part: `lstm.weight_ih_l1` -> `lstm.l1`.
        Some((module, part)) => match part.rsplit_once("_l") {
            Some((_, n)) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => {
                format!("{module}.l{n}")
            }
            _ => module.to_string(),
        },
        None => name.clone(),
    }
}

/// What to change when a graph's shapes are too large: the batch, the window
/// (--seq-len) and, at inference, --chunk set every shape but the
/// parameters' (those are the config's, checked before).
pub const SHAPE_HINT: &str =
    "use a smaller --batch or --seq-len (training), or --chunk (uvo infer)";

/// Every tensor of the graph and every saved or scratch buffer of its ops
/// fits one buffer of this adapter: checked before any is made, so that a
/// batch too large is an error naming the tensor, not a stop inside wgpu.
fn check_sizes(gpu: &Gpu, graph: &Graph) -> Result<()> {
    let bytes = |shape: &[usize]| 4 * shape.iter().product::<usize>() as u64;
    for t in graph.tensor_ids() {
        let info = graph.info(t);
        gpu.check_buffer_bytes(
            bytes(&info.shape),
            &format!("tensor {} {:?} ({SHAPE_HINT})", info.name, info.shape),
        )?;
    }
    for node in graph.nodes() {
        let shapes: Vec<Vec<usize>> = node
            .inputs
            .iter()
            .map(|t| graph.shape(*t).to_vec())
            .collect();
        for s in node
            .op
            .saved_shapes(&shapes)
            .iter()
            .chain(&node.op.forward_scratch_shapes(&shapes))
            .chain(&node.op.backward_scratch_shapes(&shapes))
        {
            gpu.check_buffer_bytes(
                bytes(s),
                &format!("a {} buffer {s:?} ({SHAPE_HINT})", node.op.name()),
            )?;
        }
    }
    Ok(())
}
