//! A compiled step for fixed shapes: forward, backward and optimizer update
//! recorded once into one list of dispatches over buffers allocated once
//! (shared by liveness). A step writes the inputs, submits the list once and
//! then reads back only the tensors asked for, through staging buffers that
//! were also allocated at compile time.

use super::liveness::{self, Lifetime};
use super::optimizer::{Optimizer, RecordedOptimizer};
use super::schedule::{self, Root, Schedule, Step};
use super::tape::{Graph, TensorId, TensorKind};
use crate::gpu::{allocated, kernel, Dispatch, Gpu};
use crate::op::{BackwardCtx, ForwardCtx, Kept};
use crate::ops::elementwise::{self, Unary};
use crate::tensor::{numel, TensorRef};
use anyhow::{anyhow, bail, Context as _, Result};
use std::cell::Cell;
use std::collections::{HashMap, HashSet};
use std::sync::Arc;

/// What to compile. Build it with the methods (new fields may come):
/// `PlanOptions::inference().keep(&[y])`,
/// `PlanOptions::training(loss, OptimizerSettings::sgd(0.1, 0.0))`,
/// `PlanOptions::seeded(y)` (the gradient of `y` written before each step).
#[derive(Default)]
pub struct PlanOptions {
    /// A one-element tensor; with it, the plan also computes the gradient of
    /// it w.r.t. every parameter.
    pub loss: Option<TensorId>,
    /// Instead of a loss: a computed tensor that no op reads, whose gradient
    /// the host writes ([`Plan::write_gradient`]) before each step; the
    /// backward starts from it.
    pub seed: Option<TensorId>,
    /// Inputs whose gradients are wanted too ([`Plan::gradient`]).
    pub input_gradients: Vec<TensorId>,
    /// Applied after the backward (needs a loss or a seed).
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
        Self::gradients(loss).with_optimizer(optimizer)
    }

    /// Forward, then the backward from the gradient of `output` that the
    /// host writes before each step ([`Plan::write_gradient`]).
    pub fn seeded(output: TensorId) -> Self {
        Self {
            seed: Some(output),
            ..Self::default()
        }
    }

    /// Apply `optimizer` after the backward.
    pub fn with_optimizer(mut self, optimizer: impl Optimizer + 'static) -> Self {
        self.optimizer = Some(Box::new(optimizer));
        self
    }

    /// Also compute the gradients of these inputs.
    pub fn input_gradients(mut self, inputs: &[TensorId]) -> Self {
        self.input_gradients.extend_from_slice(inputs);
        self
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

/// What part of a step a dispatch belongs to (for profiles).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Forward,
    /// Node backwards, gradient seeds and accumulations.
    Backward,
    Optimizer,
    /// Dispatches a caller appended ([`Plan::append_after_update`]).
    AfterUpdate,
}

/// Where a dispatch of the step comes from: its phase and, for forward and
/// backward dispatches, the graph node (an index into `Graph::nodes`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DispatchOrigin {
    pub phase: Phase,
    pub node: Option<usize>,
}

/// Which dispatches of the step a submit runs: all of them, or the step
/// split in two submits (the forward, then the rest: backward, update and
/// what follows it), e.g. to evaluate a training plan's loss without
/// updating, or to compute a gradient to seed from the forward's outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    Whole,
    Forward,
    AfterForward,
    /// No dispatch: only the readback of the tensors asked for and the
    /// optimizer's scalars.
    ReadBack,
}

pub struct Plan {
    gpu: Arc<Gpu>,
    dispatches: Vec<Dispatch>,
    origins: Vec<DispatchOrigin>,
    /// Forward dispatches that read only parameters (the weights' packing
    /// of an inference plan): run before the first forward after any of
    /// `prepare_reads` is written, not every step.
    prepare: Vec<Dispatch>,
    prepare_origins: Vec<DispatchOrigin>,
    prepare_reads: HashSet<TensorId>,
    /// Whether `prepare` has run since the parameters it reads were last written.
    prepared: Cell<bool>,
    /// The forward's dispatches come first: this many.
    forward_len: usize,
    /// Persistent tensors (inputs, parameters, kept): buffer and shape.
    persistent: HashMap<TensorId, (wgpu::Buffer, Vec<usize>)>,
    grads: HashMap<TensorId, wgpu::Buffer>,
    /// Two staging buffers per readable tensor, so that one step's results
    /// can wait while the next step runs.
    staging: HashMap<TensorId, [wgpu::Buffer; 2]>,
    next_set: Cell<usize>,
    set_busy: [Cell<bool>; 2],
    optimizer: Option<RecordedOptimizer>,
    /// The optimizer's scalars and their count, with two staging buffers.
    optimizer_readback: Option<(wgpu::Buffer, usize, [wgpu::Buffer; 2])>,
    memory: MemoryReport,
    loss: Option<TensorId>,
    /// With a seeded backward: the seed's gradient buffer (host written).
    seed_grad: Option<(TensorId, wgpu::Buffer)>,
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
        let root = match (options.loss, options.seed) {
            (Some(_), Some(_)) => bail!("a plan has a loss or a seeded tensor, not both"),
            (Some(l), None) => Some(Root::Loss(l)),
            (None, Some(s)) => Some(Root::Seeded(s)),
            (None, None) => None,
        };
        if options.optimizer.is_some() && root.is_none() {
            bail!("an optimizer needs a loss (or a seeded tensor) to differentiate");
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
        let sched = schedule::build(self, root, &keep, &options.input_gradients)?;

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
        let fixed_parameters = options.optimizer.is_none() && packs_weights_once();
        let (recorded, op_scratch_bytes) =
            allocated::counting(|| record(gpu, self, &sched, &buffer_of, fixed_parameters));
        let Recorded {
            mut dispatches,
            mut origins,
            prepare,
            prepare_origins,
            prepare_reads,
        } = recorded?;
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
            origins.resize(
                dispatches.len(),
                DispatchOrigin {
                    phase: Phase::Optimizer,
                    node: None,
                },
            );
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
        let grads = sched
            .grad
            .iter()
            .chain(&sched.input_grad)
            .map(|&(p, g)| (p, buf(g)))
            .collect();
        let mut readable: Vec<TensorId> = keep.clone();
        readable.extend(options.loss);
        let staging_pair = |bytes: u64| {
            let make = || {
                gpu.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("uvo.plan.staging"),
                    size: bytes,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            };
            [make(), make()]
        };
        let staging = readable
            .into_iter()
            .map(|t| (t, staging_pair(bytes_of(self.shape(t)))))
            .collect();
        let optimizer_readback = optimizer
            .as_ref()
            .and_then(|o| o.scalars.clone())
            .map(|(b, n)| (b, n, staging_pair((n * 4) as u64)));
        let seed_grad = sched.seed_grad.map(|(t, g)| (t, buf(g)));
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
        let forward_len = origins
            .iter()
            .take_while(|o| o.phase == Phase::Forward)
            .count();
        Ok(Plan {
            gpu: gpu.clone(),
            dispatches,
            origins,
            prepare,
            prepare_origins,
            prepare_reads,
            prepared: Cell::new(false),
            forward_len,
            persistent,
            grads,
            staging,
            next_set: Cell::new(0),
            set_busy: [Cell::new(false), Cell::new(false)],
            optimizer,
            optimizer_readback,
            memory,
            loss: options.loss,
            seed_grad,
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

/// The recorded dispatches of a step, and those taken out of it to run
/// only after the parameters they read are written.
struct Recorded {
    dispatches: Vec<Dispatch>,
    origins: Vec<DispatchOrigin>,
    prepare: Vec<Dispatch>,
    prepare_origins: Vec<DispatchOrigin>,
    prepare_reads: HashSet<TensorId>,
}

/// `fixed_parameters`: the plan has no optimizer, so its parameters change
/// only when the host writes them, and a forward dispatch that reads only
/// parameters into its op's own buffers ([`Dispatch::reads_only_inputs`])
/// moves to the prepare list.
fn record(
    gpu: &Gpu,
    graph: &Graph,
    sched: &Schedule,
    buffer_of: &[Option<wgpu::Buffer>],
    fixed_parameters: bool,
) -> Result<Recorded> {
    let view = |b: usize| placed(sched, buffer_of, b);
    let values = |ts: &[TensorId]| {
        ts.iter()
            .map(|t| view(sched.value[t.0]))
            .collect::<Vec<_>>()
    };
    let mut out = Vec::new();
    let mut origins = Vec::new();
    let (mut prepare, mut prepare_origins, mut prepare_reads) =
        (Vec::new(), Vec::new(), HashSet::new());
    let kept: Vec<Kept> = graph.nodes.iter().map(|_| Kept::default()).collect();
    // Seeds and accumulations count as part of the node whose backward they follow.
    let mut backward_node = None;
    for step in &sched.steps {
        let origin = match step {
            Step::Forward { node, .. } => DispatchOrigin {
                phase: Phase::Forward,
                node: Some(*node),
            },
            Step::Backward { node, .. } => {
                backward_node = Some(*node);
                DispatchOrigin {
                    phase: Phase::Backward,
                    node: Some(*node),
                }
            }
            Step::Fill { .. } | Step::Accumulate { .. } => DispatchOrigin {
                phase: Phase::Backward,
                node: backward_node,
            },
        };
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
                    kept: &kept[*node],
                };
                let recorded = n.op.forward(&ctx).with_context(|| {
                    format!("recording forward of op {} (node {node})", n.op.name())
                })?;
                for d in recorded {
                    match parameters_only(graph, &n.inputs, &d, fixed_parameters) {
                        Some(reads) => {
                            prepare_reads.extend(reads);
                            prepare.push(d);
                            prepare_origins.push(origin);
                        }
                        None => out.push(d),
                    }
                }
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
                    kept: &kept[*node],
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
        origins.resize(out.len(), origin);
    }
    Ok(Recorded {
        dispatches: out,
        origins,
        prepare,
        prepare_origins,
        prepare_reads,
    })
}

/// Whether plans without an optimizer take the weights' packing out of the
/// step (`UVO_PACK_ONCE=off`: every step, as training plans do; for
/// side-by-side timing).
fn packs_weights_once() -> bool {
    !matches!(
        std::env::var("UVO_PACK_ONCE").as_deref(),
        Ok("off") | Ok("0")
    )
}

/// The parameters a forward dispatch of a node with `inputs` reads, where
/// it reads nothing else and the plan's parameters are fixed.
fn parameters_only(
    graph: &Graph,
    inputs: &[TensorId],
    d: &Dispatch,
    fixed_parameters: bool,
) -> Option<Vec<TensorId>> {
    let mask = d.reads_only_inputs.filter(|_| fixed_parameters)?;
    let reads: Vec<TensorId> = inputs
        .iter()
        .enumerate()
        .filter(|(i, _)| mask & (1 << i) != 0)
        .map(|(_, &t)| t)
        .collect();
    reads
        .iter()
        .all(|&t| graph.info(t).kind == TensorKind::Parameter)
        .then_some(reads)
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
        if self.prepare_reads.contains(&t) {
            self.prepared.set(false);
        }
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

    /// The gradient of the loss (or the seeded tensor) w.r.t. `t` after the
    /// last step: a parameter, or an input named in
    /// [`PlanOptions::input_gradients`].
    pub fn gradient(&self, t: TensorId) -> Result<Vec<f32>> {
        let g = self.gradient_buffer(t).ok_or_else(|| {
            anyhow!("{t:?} is neither a parameter of a plan with a backward nor an input whose gradient was asked for")
        })?;
        let n = self.persistent.get(&t).map(|(_, s)| numel(s)).unwrap_or(0);
        self.gpu.read_f32(g, n)
    }

    /// The gradient buffer of a parameter or of an input asked for.
    pub fn gradient_buffer(&self, t: TensorId) -> Option<&wgpu::Buffer> {
        self.grads.get(&t)
    }

    /// Writes the gradient of the seeded tensor ([`PlanOptions::seeded`]),
    /// from which the next step's backward starts.
    pub fn write_gradient(&self, t: TensorId, data: &[f32]) -> Result<()> {
        let Some((seed, buffer)) = self.seed_grad.as_ref().filter(|(s, _)| *s == t) else {
            bail!("{t:?} is not the seeded tensor of this plan (PlanOptions::seeded)");
        };
        let n = numel(&self.persistent[seed].1);
        if data.len() != n {
            bail!("the gradient of {t:?} needs {n} values, got {}", data.len());
        }
        self.gpu
            .queue
            .write_buffer(buffer, 0, bytemuck::cast_slice(data));
        Ok(())
    }

    /// Appends dispatches to every step, after the optimizer's update (such
    /// as the batch-norm running statistics, which follow each update).
    pub fn append_after_update(&mut self, dispatches: Vec<Dispatch>) {
        self.origins.resize(
            self.origins.len() + dispatches.len(),
            DispatchOrigin {
                phase: Phase::AfterUpdate,
                node: None,
            },
        );
        self.dispatches.extend(dispatches);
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

    /// Like [`Plan::step`] for a part of the step, with the optimizer's scalars.
    pub fn step_part(
        &self,
        part: Part,
        inputs: &[(TensorId, &[f32])],
        read: &[TensorId],
    ) -> Result<StepResults> {
        self.submit_part(part, inputs, read)?.finish()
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
        self.submit_part(Part::Whole, inputs, read)
    }

    /// Like [`Plan::submit`] for a part of the step. The carry copies follow
    /// the forward; the optimizer's scalars are read after a part that holds
    /// the update.
    pub fn submit_part(
        &self,
        part: Part,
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
        let dispatches = match part {
            Part::Whole => &self.dispatches[..],
            Part::Forward => &self.dispatches[..self.forward_len],
            Part::AfterForward => &self.dispatches[self.forward_len..],
            Part::ReadBack => &[],
        };
        if matches!(part, Part::Whole | Part::Forward) && !self.prepared.get() {
            kernel::encode(&mut enc, &self.prepare);
            self.prepared.set(true);
        }
        kernel::encode(&mut enc, dispatches);
        if matches!(part, Part::Whole | Part::Forward) {
            for (from, to, bytes) in &self.carry {
                enc.copy_buffer_to_buffer(from, 0, to, 0, *bytes);
            }
        }
        let mut reads = Vec::new();
        for t in read {
            let staging = &self.staging[t][set];
            let (buffer, shape) = &self.persistent[t];
            enc.copy_buffer_to_buffer(buffer, 0, staging, 0, (numel(shape) * 4) as u64);
            reads.push((staging, numel(shape)));
        }
        // The optimizer's scalars come back last, with the same map and wait.
        let optimizer_read = self
            .optimizer_readback
            .as_ref()
            .filter(|_| part != Part::Forward);
        if let Some((buffer, n, staging)) = optimizer_read {
            enc.copy_buffer_to_buffer(buffer, 0, &staging[set], 0, (*n * 4) as u64);
            reads.push((&staging[set], *n));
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
            optimizer: optimizer_read.is_some(),
        })
    }

    /// Where each dispatch of [`Plan::dispatches`] comes from.
    pub fn dispatch_origins(&self) -> &[DispatchOrigin] {
        &self.origins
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

    /// The dispatches taken out of the step (weights packed from fixed
    /// parameters), run before the first forward after those are written,
    /// with where each comes from.
    pub fn prepare_dispatches(&self) -> (&[Dispatch], &[DispatchOrigin]) {
        (&self.prepare, &self.prepare_origins)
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
    /// Whether the last read is the optimizer's scalars.
    optimizer: bool,
}

/// The results of one step: the tensors asked for, in order, and the
/// optimizer's per-step scalars (empty without an optimizer), e.g.
/// `ops::optim::SCALAR_GRAD_NORM`.
#[derive(Clone, Debug, Default)]
pub struct StepResults {
    pub tensors: Vec<Vec<f32>>,
    pub optimizer: Vec<f32>,
}

impl PendingStep<'_> {
    /// Blocks until this step is done and returns the requested tensors.
    pub fn wait(self) -> Result<Vec<Vec<f32>>> {
        Ok(self.finish()?.tensors)
    }

    /// Blocks until this step is done and returns the tensors and the
    /// optimizer's scalars.
    pub fn finish(self) -> Result<StepResults> {
        let mut out = StepResults::default();
        let optimizer = self.optimizer;
        let count = self.reads.len();
        self.collect(|i, data| {
            if optimizer && i + 1 == count {
                out.optimizer = data.to_vec();
            } else {
                out.tensors.push(data.to_vec());
            }
        })?;
        Ok(out)
    }

    /// Blocks until this step is done and copies the requested tensors into
    /// `outs` (one slice per tensor, of its length), allocating nothing.
    pub fn wait_into(self, outs: &mut [&mut [f32]]) -> Result<()> {
        let wanted = self.reads.len() - self.optimizer as usize;
        if outs.len() != wanted {
            bail!("{} output slices for {wanted} read tensors", outs.len());
        }
        for (o, (_, n, _)) in outs.iter().zip(&self.reads) {
            if o.len() != *n {
                bail!("an output slice of {} values for a tensor of {n}", o.len());
            }
        }
        self.collect(|i, data| {
            if i < wanted {
                outs[i].copy_from_slice(data);
            }
        })
    }

    fn collect(mut self, mut sink: impl FnMut(usize, &[f32])) -> Result<()> {
        let index = self.index.take();
        self.plan
            .gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: index,
                timeout: None,
            })
            .context("device poll failed")?;
        for (i, (staging, n, rx)) in self.reads.drain(..).enumerate() {
            rx.recv()
                .context("readback callback dropped")?
                .context("staging map failed")?;
            {
                let range = staging
                    .slice(..)
                    .get_mapped_range()
                    .context("mapped range unavailable")?;
                sink(i, &bytemuck::cast_slice::<u8, f32>(&range)[..n]);
            }
            staging.unmap();
        }
        Ok(())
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
