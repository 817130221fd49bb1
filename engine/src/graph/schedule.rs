//! From a tape to a list of steps over virtual buffers: the forward nodes,
//! then reverse-mode autodiff (seed, each node's backward in reverse order,
//! accumulation where a tensor feeds several ops), then the optimizer.
//! Buffers are virtual here; `liveness` places them.

use super::tape::{Graph, TensorId, TensorKind};
use crate::op::Shape;
use crate::tensor::numel;
use anyhow::{bail, Result};

/// A buffer the schedule needs, before placement.
#[derive(Clone, Debug)]
pub struct VirtualBuffer {
    pub label: String,
    pub shape: Shape,
    /// Allocated on its own and kept across steps (inputs, parameters,
    /// their gradients, tensors the host reads, optimizer state).
    pub persistent: bool,
}

#[derive(Clone, Debug)]
pub enum Step {
    Forward {
        node: usize,
        saved: Vec<usize>,
        scratch: Vec<usize>,
    },
    /// `buf = value` (the gradient seed, or zero gradients).
    Fill { buf: usize, value: f32 },
    Backward {
        node: usize,
        saved: Vec<usize>,
        scratch: Vec<usize>,
        grad_outputs: Vec<usize>,
        grad_inputs: Vec<Option<usize>>,
    },
    /// `dst += src`
    Accumulate { dst: usize, src: usize },
}

pub struct Schedule {
    pub buffers: Vec<VirtualBuffer>,
    pub steps: Vec<Step>,
    /// Value buffer of every tensor.
    pub value: Vec<usize>,
    /// Gradient buffer of every parameter (when there is a backward).
    pub grad: Vec<(TensorId, usize)>,
    /// Gradient buffer of every input asked for (persistent).
    pub input_grad: Vec<(TensorId, usize)>,
    /// With [`Root::Seeded`]: the root and its gradient buffer, which the host writes.
    pub seed_grad: Option<(TensorId, usize)>,
}

/// Where the reverse sweep starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Root {
    /// A one-element loss; its gradient is 1.
    Loss(TensorId),
    /// A computed tensor of any shape that no op reads; its gradient is
    /// written from outside before each step (a loss computed elsewhere, or
    /// a vector-Jacobian product).
    Seeded(TensorId),
}

impl Root {
    pub fn tensor(self) -> TensorId {
        match self {
            Root::Loss(t) | Root::Seeded(t) => t,
        }
    }
}

impl Schedule {
    fn add(&mut self, label: String, shape: Shape, persistent: bool) -> usize {
        self.buffers.push(VirtualBuffer {
            label,
            shape,
            persistent,
        });
        self.buffers.len() - 1
    }

    /// The virtual buffers a step touches (their lifetimes cover it).
    pub fn uses(&self, graph: &Graph, step: &Step) -> Vec<usize> {
        let node_values = |node: usize| {
            let n = &graph.nodes[node];
            n.inputs
                .iter()
                .chain(&n.outputs)
                .map(|t| self.value[t.0])
                .collect::<Vec<_>>()
        };
        match step {
            Step::Forward {
                node,
                saved,
                scratch,
            } => [node_values(*node), saved.clone(), scratch.clone()].concat(),
            Step::Fill { buf, .. } => vec![*buf],
            Step::Backward {
                node,
                saved,
                scratch,
                grad_outputs,
                grad_inputs,
            } => {
                let n = &graph.nodes[*node];
                let ins = n
                    .inputs
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| n.op.backward_uses_input(*i))
                    .map(|(_, t)| self.value[t.0]);
                let outs = n
                    .outputs
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| n.op.backward_uses_output(*i))
                    .map(|(_, t)| self.value[t.0]);
                let mut v: Vec<usize> = ins.chain(outs).collect();
                v.extend([saved.clone(), scratch.clone(), grad_outputs.clone()].concat());
                v.extend(grad_inputs.iter().flatten());
                v
            }
            Step::Accumulate { dst, src } => vec![*dst, *src],
        }
    }
}

/// Builds the steps. `root` turns on the backward; `keep` are tensors the
/// host reads after a step; `input_grads` are inputs whose gradients are
/// wanted besides the parameters'. Every parameter's gradient is
/// persistent, so an optimizer recorded after these steps (`Plan`) can read
/// it.
pub fn build(
    graph: &Graph,
    root: Option<Root>,
    keep: &[TensorId],
    input_grads: &[TensorId],
) -> Result<Schedule> {
    let nt = graph.tensors.len();
    let mut s = Schedule {
        buffers: Vec::new(),
        steps: Vec::new(),
        value: Vec::with_capacity(nt),
        grad: Vec::new(),
        input_grad: Vec::new(),
        seed_grad: None,
    };
    for &k in keep.iter().chain(input_grads) {
        if k.0 >= nt {
            bail!("tensor {k:?} is not in the graph");
        }
    }
    if let Some(r) = root {
        if r.tensor().0 >= nt {
            bail!("the backward's root {:?} is not in the graph", r.tensor());
        }
    }
    for &t in input_grads {
        if graph.tensors[t.0].kind != TensorKind::Input {
            bail!(
                "a gradient was asked for {}, which is not an input",
                graph.tensors[t.0].name
            );
        }
        if root.is_none() {
            bail!("input gradients need a loss or a seeded tensor to differentiate");
        }
    }
    for (i, t) in graph.tensors.iter().enumerate() {
        let persistent = !matches!(t.kind, TensorKind::Computed { .. })
            || keep.contains(&TensorId(i))
            || root.map(Root::tensor) == Some(TensorId(i));
        let v = s.add(t.name.clone(), t.shape.clone(), persistent);
        s.value.push(v);
    }

    for (ni, node) in graph.nodes.iter().enumerate() {
        let in_shapes: Vec<Shape> = node
            .inputs
            .iter()
            .map(|t| graph.tensors[t.0].shape.clone())
            .collect();
        let saved = node
            .op
            .saved_shapes(&in_shapes)
            .into_iter()
            .enumerate()
            .map(|(i, sh)| s.add(format!("{}#{ni}.saved{i}", node.op.name()), sh, false))
            .collect();
        let scratch = node
            .op
            .forward_scratch_shapes(&in_shapes)
            .into_iter()
            .enumerate()
            .map(|(i, sh)| s.add(format!("{}#{ni}.fscratch{i}", node.op.name()), sh, false))
            .collect();
        s.steps.push(Step::Forward {
            node: ni,
            saved,
            scratch,
        });
    }

    let Some(root) = root else { return Ok(s) };
    let loss = root.tensor();
    match root {
        Root::Loss(_) if numel(&graph.tensors[loss.0].shape) != 1 => bail!(
            "loss {} has shape {:?}; a loss must hold one value",
            graph.tensors[loss.0].name,
            graph.tensors[loss.0].shape
        ),
        Root::Seeded(_) if graph.nodes.iter().any(|n| n.inputs.contains(&loss)) => bail!(
            "seeded tensor {} feeds another op; seed only a final output",
            graph.tensors[loss.0].name
        ),
        _ => {}
    }

    // needs_grad: depends on a parameter (or an input asked for) through differentiable inputs.
    let mut needs = vec![false; nt];
    for (i, t) in graph.tensors.iter().enumerate() {
        needs[i] = t.kind == TensorKind::Parameter || input_grads.contains(&TensorId(i));
    }
    for node in &graph.nodes {
        let any = node
            .inputs
            .iter()
            .enumerate()
            .any(|(i, t)| node.op.differentiable_input(i) && needs[t.0]);
        for o in &node.outputs {
            needs[o.0] = any;
        }
    }
    // relevant: the loss depends on it (through differentiable inputs).
    let mut relevant = vec![false; nt];
    relevant[loss.0] = true;
    for node in graph.nodes.iter().rev() {
        if node.outputs.iter().any(|o| relevant[o.0]) {
            for (i, t) in node.inputs.iter().enumerate() {
                if node.op.differentiable_input(i) {
                    relevant[t.0] = true;
                }
            }
        }
    }
    let wanted = |t: TensorId| needs[t.0] && relevant[t.0];

    let mut grad: Vec<Option<usize>> = vec![None; nt];
    let grad_label = |t: TensorId| format!("grad({})", graph.tensors[t.0].name);
    let grad_is_persistent =
        |t: TensorId| graph.tensors[t.0].kind == TensorKind::Parameter || input_grads.contains(&t);
    if wanted(loss) {
        let g = match root {
            Root::Loss(_) => {
                let g = s.add(grad_label(loss), vec![1], false);
                s.steps.push(Step::Fill { buf: g, value: 1.0 });
                g
            }
            Root::Seeded(_) => {
                let g = s.add(grad_label(loss), graph.tensors[loss.0].shape.clone(), true);
                s.seed_grad = Some((loss, g));
                g
            }
        };
        grad[loss.0] = Some(g);
    }
    for (ni, node) in graph.nodes.iter().enumerate().rev() {
        let slots: Vec<bool> = node
            .inputs
            .iter()
            .enumerate()
            .map(|(i, t)| node.op.differentiable_input(i) && wanted(*t))
            .collect();
        if !slots.iter().any(|&b| b) || !node.outputs.iter().any(|o| relevant[o.0]) {
            continue;
        }
        let mut grad_outputs = Vec::new();
        for &o in &node.outputs {
            let g = match grad[o.0] {
                Some(g) => g,
                None => {
                    // Nothing downstream uses this output: its gradient is zero.
                    let z = s.add(
                        format!("zero {}", grad_label(o)),
                        graph.tensors[o.0].shape.clone(),
                        false,
                    );
                    s.steps.push(Step::Fill { buf: z, value: 0.0 });
                    z
                }
            };
            grad_outputs.push(g);
        }
        let mut grad_inputs = Vec::new();
        let mut accumulate = Vec::new();
        for (i, &t) in node.inputs.iter().enumerate() {
            if !slots[i] {
                grad_inputs.push(None);
                continue;
            }
            match grad[t.0] {
                None => {
                    let g = s.add(
                        grad_label(t),
                        graph.tensors[t.0].shape.clone(),
                        grad_is_persistent(t),
                    );
                    grad[t.0] = Some(g);
                    grad_inputs.push(Some(g));
                }
                Some(g) => {
                    // Second and later uses write a temporary that is added in.
                    let tmp = s.add(
                        format!("{} part", grad_label(t)),
                        graph.tensors[t.0].shape.clone(),
                        false,
                    );
                    grad_inputs.push(Some(tmp));
                    accumulate.push(Step::Accumulate { dst: g, src: tmp });
                }
            }
        }
        let in_shapes: Vec<Shape> = node
            .inputs
            .iter()
            .map(|t| graph.tensors[t.0].shape.clone())
            .collect();
        let saved = match &s.steps[ni] {
            Step::Forward { saved, .. } => saved.clone(),
            _ => unreachable!("forward steps come first, one per node"),
        };
        let scratch = node
            .op
            .backward_scratch_shapes(&in_shapes)
            .into_iter()
            .enumerate()
            .map(|(i, sh)| s.add(format!("{}#{ni}.bscratch{i}", node.op.name()), sh, false))
            .collect();
        s.steps.push(Step::Backward {
            node: ni,
            saved,
            scratch,
            grad_outputs,
            grad_inputs,
        });
        s.steps.extend(accumulate);
    }

    let mut grad_of = |t: TensorId, s: &mut Schedule| match grad[t.0] {
        Some(g) => g,
        None => {
            // The root does not depend on this tensor: zero gradient.
            let g = s.add(grad_label(t), graph.tensors[t.0].shape.clone(), true);
            s.steps.push(Step::Fill { buf: g, value: 0.0 });
            grad[t.0] = Some(g);
            g
        }
    };
    for p in graph.parameters() {
        let g = grad_of(p, &mut s);
        s.grad.push((p, g));
    }
    for &t in input_grads {
        let g = grad_of(t, &mut s);
        s.input_grad.push((t, g));
    }
    Ok(s)
}
