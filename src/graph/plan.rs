//! A compiled step for fixed shapes: forward, backward and optimizer update
//! recorded once into one list of dispatches over buffers allocated once
//! (shared by liveness). A step writes the inputs, submits the list once and
//! then reads back only the tensors asked for, through staging buffers that
//! were also allocated at compile time.

use super::liveness::{self, Lifetime};
use super::op::{BackwardCtx, ForwardCtx};
use super::optimizer::{Optimizer, RecordedOptimizer};
use super::schedule::{self, Schedule, Step};
use super::tape::{Graph, TensorId};
use crate::gpu::{allocated, kernel, Dispatch, Gpu};
use crate::ops::elementwise::{self, Unary};
use crate::tensor::{numel, TensorRef};
use anyhow::{anyhow, bail, Context as _, Result};
use std::cell::Cell;
use std::collections::HashMap;
use std::sync::Arc;

/// What to compile. Build it with the methods (new fields may come):
/// `PlanOptions::inference().keep(&[y])`,
/// `PlanOptions::training(loss, OptimizerSettings::sgd(0.1, 0.0))`.
#[derive(Default)]
pub struct PlanOptions {
    /// A one-element tensor; with it, the plan also computes the gradient of
    /// it w.r.t. every parameter.
    pub loss: Option<TensorId>,
    /// Applied after the backward (needs `loss`).
    pub optimizer: Option<Box<dyn Optimizer>>,
    /// Tensors the host reads after a step (the loss is always kept).
    pub keep: Vec<TensorId>,
    /// State carried on the GPU from one step to the next: after each step
    /// `from` (a computed tensor) is copied into `to` (an input of the same
    /// shape), e.g. the LSTM state of a streaming plan.
    pub carry: Vec<(TensorId, TensorId)>,
}

impl PlanOptions {
    /// Forward only.
    pub fn inference() -> Self {
        Self::default()
    }

    /// Forward, gradients of `loss` w.r.t. every parameter, and no update.
    pub fn gradients(loss: TensorId) -> Self {
        Self {
            loss: Some(loss),
            ..Self::default()
        }
    }

    /// Forward, backward of `loss` and the `optimizer` update.
    pub fn training(loss: TensorId, optimizer: impl Optimizer + 'static) -> Self {
        Self {
            loss: Some(loss),
            optimizer: Some(Box::new(optimizer)),
            ..Self::default()
        }
    }

    /// Also keep these tensors readable after a step.
    pub fn keep(mut self, tensors: &[TensorId]) -> Self {
        self.keep.extend_from_slice(tensors);
        self
    }

    /// Copy `from` into the input `to` after every step.
    pub fn carry(mut self, from: TensorId, to: TensorId) -> Self {
        self.carry.push((from, to));
        self
    }
}

/// Bytes of the plan's buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryReport {
    /// Transient buffers if each had its own allocation.
    pub naive_bytes: u64,
    /// Transient buffers as placed by liveness.
    pub planned_bytes: u64,
    /// Inputs, parameters, gradients, kept tensors, optimizer state (with
    /// its kernels' uniform blocks).
    pub persistent_bytes: u64,
    /// Number of physical transient buffers.
    pub transient_buffers: usize,
    /// Buffers the ops create for themselves while recorded, out of the
    /// graph's sight (conv2d's packed operands and split-K partials), and
    /// the dispatches' uniform blocks.
    pub op_scratch_bytes: u64,
}

impl MemoryReport {
    /// Everything the plan holds on the device (staging for reads aside).
    pub fn total_bytes(&self) -> u64 {
        self.planned_bytes + self.persistent_bytes + self.op_scratch_bytes
    }
}

pub struct Plan {
    gpu: Arc<Gpu>,
    dispatches: Vec<Dispatch>,
    /// Persistent tensors (inputs, parameters, kept): buffer and shape.
    persistent: HashMap<TensorId, (wgpu::Buffer, Vec<usize>)>,
    grads: HashMap<TensorId, wgpu::Buffer>,
    /// Two staging buffers per readable tensor, so that one step's results
    /// can wait while the next step runs.
    staging: HashMap<TensorId, [wgpu::Buffer; 2]>,
    next_set: Cell<usize>,
    set_busy: [Cell<bool>; 2],
    optimizer: Option<RecordedOptimizer>,
    memory: MemoryReport,
    loss: Option<TensorId>,
    carry: Vec<(wgpu::Buffer, wgpu::Buffer, u64)>,
    /// Keeps the transient buffers alive (the dispatches bind them).
    _transient: Vec<wgpu::Buffer>,
}

fn bytes_of(shape: &[usize]) -> u64 {
    (numel(shape).max(1) * 4) as u64
}

impl Graph {
    /// Compiles the tape into a [`Plan`].
    pub fn compile(&self, gpu: &Arc<Gpu>, options: PlanOptions) -> Result<Plan> {
        if options.optimizer.is_some() && options.loss.is_none() {
            bail!("an optimizer needs a loss to differentiate");
        }
        for &(from, to) in &options.carry {
            for t in [from, to] {
                if t.0 >= self.tensors.len() {
                    bail!("carried tensor {t:?} is not in the graph");
                }
            }
            if self.info(to).kind != super::tape::TensorKind::Input {
                bail!("carry target {} must be an input", self.info(to).name);
            }
            if self.shape(from) != self.shape(to) {
                bail!(
                    "carry {} {:?} -> {} {:?}: shapes differ",
                    self.info(from).name,
                    self.shape(from),
                    self.info(to).name,
                    self.shape(to)
                );
            }
        }
        let mut keep = options.keep.clone();
        keep.extend(options.carry.iter().map(|c| c.0));
        let sched = schedule::build(self, options.loss, &keep)?;

        // Lifetimes of the transient buffers.
        let mut first = vec![usize::MAX; sched.buffers.len()];
        let mut last = vec![0usize; sched.buffers.len()];
        for (si, step) in sched.steps.iter().enumerate() {
            for b in sched.uses(self, step) {
                first[b] = first[b].min(si);
                last[b] = last[b].max(si);
            }
        }
        let transient: Vec<usize> = (0..sched.buffers.len())
            .filter(|&b| !sched.buffers[b].persistent && first[b] != usize::MAX)
            .collect();
        let lifetimes: Vec<Lifetime> = transient
            .iter()
            .map(|&b| Lifetime {
                bytes: bytes_of(&sched.buffers[b].shape),
                first: first[b],
                last: last[b],
            })
            .collect();
        let assignment = liveness::assign(&lifetimes);

        let physical: Vec<wgpu::Buffer> = assignment
            .slot_bytes
            .iter()
            .enumerate()
            .map(|(i, &bytes)| gpu.storage_buffer(&format!("uvo.plan.slot{i}"), bytes))
            .collect();
        let mut buffer_of: Vec<Option<wgpu::Buffer>> = vec![None; sched.buffers.len()];
        for (i, &b) in transient.iter().enumerate() {
            buffer_of[b] = Some(physical[assignment.slot_of[i]].clone());
        }
        let mut persistent_bytes = 0;
        for (b, vb) in sched.buffers.iter().enumerate() {
            if vb.persistent {
                persistent_bytes += bytes_of(&vb.shape);
                buffer_of[b] = Some(gpu.storage_buffer(&vb.label, bytes_of(&vb.shape)));
            }
        }
        let (dispatches, op_scratch_bytes) =
            allocated::counting(|| record(gpu, self, &sched, &buffer_of));
        let mut dispatches = dispatches?;
        // The optimizer's update of every parameter, after the backward.
        let (optimizer, optimizer_bytes) = allocated::counting(|| -> Result<_> {
            let Some(opt) = &options.optimizer else {
                return Ok(None);
            };
            let view = |b: usize| placed(&sched, &buffer_of, b);
            let params: Vec<_> = sched
                .grad
                .iter()
                .map(|(p, _)| view(sched.value[p.0]))
                .collect();
            let grads: Vec<_> = sched.grad.iter().map(|&(_, g)| view(g)).collect();
            let recorded = opt
                .record(gpu, &params, &grads)
                .with_context(|| format!("recording the {} update", opt.name()))?;
            Ok(Some(recorded))
        });
        let optimizer = optimizer?;
        if let Some(o) = &optimizer {
            dispatches.extend(o.dispatches.iter().cloned());
        }
        persistent_bytes += optimizer_bytes;
        let memory = MemoryReport {
            naive_bytes: lifetimes.iter().map(|l| l.bytes).sum(),
            planned_bytes: assignment.planned_bytes(),
            persistent_bytes,
            transient_buffers: physical.len(),
            op_scratch_bytes,
        };

        let buf = |b: usize| {
            buffer_of[b]
                .clone()
                .expect("every scheduled buffer is placed")
        };
        let mut persistent = HashMap::new();
        for (i, t) in self.tensors.iter().enumerate() {
            if sched.buffers[sched.value[i]].persistent {
                persistent.insert(TensorId(i), (buf(sched.value[i]), t.shape.clone()));
            }
        }
        let grads = sched.grad.iter().map(|&(p, g)| (p, buf(g))).collect();
        let mut readable: Vec<TensorId> = keep.clone();
        readable.extend(options.loss);
        let staging = readable
            .into_iter()
            .map(|t| {
                let make = || {
                    gpu.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("uvo.plan.staging"),
                        size: bytes_of(self.shape(t)),
                        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    })
                };
                (t, [make(), make()])
            })
            .collect();
        let carry = options
            .carry
            .iter()
            .map(|&(from, to)| {
                (
                    persistent[&from].0.clone(),
                    persistent[&to].0.clone(),
                    (numel(self.shape(to)) * 4) as u64,
                )
            })
            .collect();
        Ok(Plan {
            gpu: gpu.clone(),
            dispatches,
            persistent,
            grads,
            staging,
            next_set: Cell::new(0),
            set_busy: [Cell::new(false), Cell::new(false)],
            optimizer,
            memory,
            loss: options.loss,
            carry,
            _transient: physical,
        })
    }
}

/// Virtual buffer `b` as the tensor it was placed in.
fn placed<'a>(
    sched: &'a Schedule,
    buffer_of: &'a [Option<wgpu::Buffer>],
    b: usize,
) -> TensorRef<'a> {
    TensorRef {
        buffer: buffer_of[b].as_ref().expect("placed"),
        shape: &sched.buffers[b].shape,
    }
}

fn record(
    gpu: &Gpu,
    graph: &Graph,
    sched: &Schedule,
    buffer_of: &[Option<wgpu::Buffer>],
) -> Result<Vec<Dispatch>> {
    let view = |b: usize| placed(sched, buffer_of, b);
    let values = |ts: &[TensorId]| {
        ts.iter()
            .map(|t| view(sched.value[t.0]))
            .collect::<Vec<_>>()
    };
    let mut out = Vec::new();
    for step in &sched.steps {
        match step {
            Step::Forward {
                node,
                saved,
                scratch,
            } => {
                let n = &graph.nodes[*node];
                let (inputs, outputs) = (values(&n.inputs), values(&n.outputs));
                let saved: Vec<_> = saved.iter().map(|&b| view(b)).collect();
                let scratch: Vec<_> = scratch.iter().map(|&b| view(b)).collect();
                let ctx = ForwardCtx {
                    gpu,
                    inputs: &inputs,
                    outputs: &outputs,
                    saved: &saved,
                    scratch: &scratch,
                };
                out.extend(n.op.forward(&ctx).with_context(|| {
                    format!("recording forward of op {} (node {node})", n.op.name())
                })?);
            }
            Step::Backward {
                node,
                saved,
                scratch,
                grad_outputs,
                grad_inputs,
            } => {
                let n = &graph.nodes[*node];
                let (inputs, outputs) = (values(&n.inputs), values(&n.outputs));
                let saved: Vec<_> = saved.iter().map(|&b| view(b)).collect();
                let scratch: Vec<_> = scratch.iter().map(|&b| view(b)).collect();
                let grad_outputs: Vec<_> = grad_outputs.iter().map(|&b| view(b)).collect();
                let grad_inputs: Vec<_> = grad_inputs.iter().map(|g| g.map(view)).collect();
                let ctx = BackwardCtx {
                    gpu,
                    inputs: &inputs,
                    outputs: &outputs,
                    saved: &saved,
                    scratch: &scratch,
                    grad_outputs: &grad_outputs,
                    grad_inputs: &grad_inputs,
                };
                out.extend(n.op.backward(&ctx).with_context(|| {
                    format!("recording backward of op {} (node {node})", n.op.name())
                })?);
            }
            Step::Fill { buf, value } => {
                let v = view(*buf);
                out.push(elementwise::fill(gpu, v.numel(), *value, v.buffer)?);
            }
            Step::Accumulate { dst, src } => {
                let (d, s) = (view(*dst), view(*src));
                out.push(elementwise::unary(
                    gpu,
                    Unary::Accumulate(1.0),
                    d.numel(),
                    s.buffer,
                    d.buffer,
                )?);
            }
        }
    }
    Ok(out)
}

impl Plan {
    /// Writes a persistent tensor (an input or a parameter).
    pub fn write(&self, t: TensorId, data: &[f32]) -> Result<()> {
        let (buffer, shape) = self.persistent.get(&t).ok_or_else(|| {
            anyhow!("tensor {t:?} is not an input, parameter or kept tensor of this plan")
        })?;
        if data.len() != numel(shape) {
            bail!(
                "tensor {t:?} of shape {shape:?} needs {} values, got {}",
                numel(shape),
                data.len()
            );
        }
        self.gpu
            .queue
            .write_buffer(buffer, 0, bytemuck::cast_slice(data));
        Ok(())
    }

    /// Reads a persistent tensor (allocates a staging buffer: not for the
    /// hot loop; use the `read` list of [`Plan::step`] there).
    pub fn read(&self, t: TensorId) -> Result<Vec<f32>> {
        let (buffer, shape) = self.persistent.get(&t).ok_or_else(|| {
            anyhow!("tensor {t:?} is not persistent in this plan; add it to PlanOptions::keep")
        })?;
        self.gpu.read_f32(buffer, numel(shape))
    }

    /// The gradient of the loss w.r.t. `param` after the last step.
    pub fn gradient(&self, param: TensorId) -> Result<Vec<f32>> {
        let g = self
            .grads
            .get(&param)
            .ok_or_else(|| anyhow!("{param:?} is not a parameter of a plan with a loss"))?;
        let n = self
            .persistent
            .get(&param)
            .map(|(_, s)| numel(s))
            .unwrap_or(0);
        self.gpu.read_f32(g, n)
    }

    /// The optimizer recorded at compile time, for its state and scalars:
    /// `plan.optimizer()?.get::<ops::optim::Optimizer>()` for
    /// [`crate::ops::optim::OptimizerSettings`].
    pub fn optimizer(&self) -> Option<&RecordedOptimizer> {
        self.optimizer.as_ref()
    }

    /// One step: writes `inputs`, submits every dispatch in one pass and one
    /// submit (with the carry copies), then reads back the `read` tensors
    /// (kept ones or the loss).
    pub fn step(&self, inputs: &[(TensorId, &[f32])], read: &[TensorId]) -> Result<Vec<Vec<f32>>> {
        self.submit(inputs, read)?.wait()
    }

    /// Like [`Plan::step`] but returns once the work is submitted; the
    /// results come from [`PendingStep::wait`]. At most two steps may be
    /// pending (their readbacks use alternate staging buffers), so a loop can
    /// submit step n + 1 before it waits for the loss of step n.
    pub fn submit(
        &self,
        inputs: &[(TensorId, &[f32])],
        read: &[TensorId],
    ) -> Result<PendingStep<'_>> {
        let set = self.next_set.get();
        if self.set_busy[set].get() {
            bail!(
                "two steps are already pending: wait for the older one before submitting another"
            );
        }
        for t in read {
            if !self.staging.contains_key(t) {
                bail!("tensor {t:?} was not kept when the plan was compiled (PlanOptions::keep)");
            }
        }
        for (t, data) in inputs {
            self.write(*t, data)?;
        }
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("uvo.plan.step"),
            });
        kernel::encode(&mut enc, &self.dispatches);
        for (from, to, bytes) in &self.carry {
            enc.copy_buffer_to_buffer(from, 0, to, 0, *bytes);
        }
        let mut reads = Vec::new();
        for t in read {
            let staging = &self.staging[t][set];
            let (buffer, shape) = &self.persistent[t];
            enc.copy_buffer_to_buffer(buffer, 0, staging, 0, (numel(shape) * 4) as u64);
            reads.push((staging, numel(shape)));
        }
        let index = self.gpu.queue.submit([enc.finish()]);
        let mut pending = Vec::new();
        for (staging, n) in reads {
            let (tx, rx) = std::sync::mpsc::channel();
            staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
            pending.push((staging, n, rx));
        }
        self.set_busy[set].set(true);
        self.next_set.set(1 - set);
        Ok(PendingStep {
            plan: self,
            set,
            index: Some(index),
            reads: pending,
        })
    }

    /// The buffer of a persistent tensor (input, parameter, kept), e.g. to
    /// bind it in another plan or copy from it; None for transient ones.
    pub fn buffer(&self, t: TensorId) -> Option<&wgpu::Buffer> {
        self.persistent.get(&t).map(|(b, _)| b)
    }

    /// The loss tensor, if the plan has one.
    pub fn loss(&self) -> Option<TensorId> {
        self.loss
    }

    pub fn memory(&self) -> MemoryReport {
        self.memory
    }

    pub fn dispatch_count(&self) -> usize {
        self.dispatches.len()
    }

    pub fn dispatches(&self) -> &[Dispatch] {
        &self.dispatches
    }
}

/// A submitted step whose readbacks have not been collected yet.
pub struct PendingStep<'p> {
    plan: &'p Plan,
    set: usize,
    index: Option<wgpu::SubmissionIndex>,
    reads: Vec<(
        &'p wgpu::Buffer,
        usize,
        std::sync::mpsc::Receiver<std::result::Result<(), wgpu::BufferAsyncError>>,
    )>,
}

impl PendingStep<'_> {
    /// Blocks until this step is done and returns the requested tensors.
    pub fn wait(mut self) -> Result<Vec<Vec<f32>>> {
        let index = self.index.take();
        self.plan
            .gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: index,
                timeout: None,
            })
            .context("device poll failed")?;
        let mut out = Vec::new();
        for (staging, n, rx) in self.reads.drain(..) {
            rx.recv()
                .context("readback callback dropped")?
                .context("staging map failed")?;
            let data = {
                let range = staging
                    .slice(..)
                    .get_mapped_range()
                    .context("mapped range unavailable")?;
                bytemuck::cast_slice::<u8, f32>(&range)[..n].to_vec()
            };
            staging.unmap();
            out.push(data);
        }
        Ok(out)
    }
}

impl Drop for PendingStep<'_> {
    fn drop(&mut self) {
        // Dropped without waiting: finish the maps so the staging buffers can
        // be used again.
        if !self.reads.is_empty() {
            let _ = self.plan.gpu.device.poll(wgpu::PollType::Wait {
                submission_index: self.index.take(),
                timeout: None,
            });
            for (staging, _, rx) in self.reads.drain(..) {
                if matches!(rx.recv(), Ok(Ok(()))) {
                    staging.unmap();
                }
            }
        }
        self.plan.set_busy[self.set].set(false);
    }
}
