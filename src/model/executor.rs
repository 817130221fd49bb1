//! Runs a recorded [`Graph`] tape with every tensor in its own persistent
//! buffer: a forward list, a backward list seeded by gradients the host
//! writes into chosen tensors, and access to every value and gradient
//! buffer (so a GPU optimizer, the LSTM state carry and `uvo forward --grad`
//! can bind them directly).
//!
//! Why not `graph::Plan`: the plan shares transient buffers by liveness and
//! keeps parameter and gradient buffers private, while the network needs
//! them bound by its own optimizer (global-norm clipping spans all
//! gradients) and seeded with an external output gradient. Memory is not
//! shared here: simple, and small for the presets this runs on.

use crate::gpu::{Dispatch, Gpu};
use crate::graph::{BackwardCtx, ForwardCtx, Graph, TensorId};
use crate::ops::elementwise::{self, Unary};
use crate::tensor::{Tensor, TensorRef};
use anyhow::{bail, Context, Result};
use std::collections::{HashMap, HashSet};

pub struct Executor {
    values: HashMap<TensorId, Tensor>,
    grads: HashMap<TensorId, Tensor>,
    forward: Vec<Dispatch>,
    backward: Vec<Dispatch>,
    /// The layer each dispatch of `forward` / `backward` belongs to (for
    /// profiles): its node's first parameter without the last name part
    /// (`encoder.conv1.weight` -> `encoder.conv1`, `lstm.weight_ih_l0` ->
    /// `lstm.l0`); empty for ops without parameters.
    forward_layers: Vec<String>,
    backward_layers: Vec<String>,
    /// Saved and scratch buffers, kept alive for the recorded bind groups.
    _internal: Vec<Tensor>,
}

fn layer_of(
    graph: &Graph,
    parameters: &HashSet<TensorId>,
    node: &crate::graph::tape::Node,
) -> String {
    match node.inputs.iter().find(|t| parameters.contains(t)) {
        Some(t) => {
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
        None => String::new(),
    }
}

fn all_tensors(graph: &Graph) -> Vec<TensorId> {
    let mut seen = HashSet::new();
    let mut out = Vec::new();
    for t in graph.parameters().into_iter().chain(
        graph
            .nodes()
            .iter()
            .flat_map(|n| n.inputs.iter().chain(&n.outputs).copied()),
    ) {
        if seen.insert(t) {
            out.push(t);
        }
    }
    out
}

impl Executor {
    /// Records the forward of every node and, if `seeds` is not empty, the
    /// backward from gradients written into the seeds' gradient buffers
    /// (seeds must not feed other nodes).
    pub fn new(gpu: &Gpu, graph: &Graph, seeds: &[TensorId]) -> Result<Self> {
        check_sizes(gpu, graph)?;
        let mut internal = Vec::new();
        let mut values = HashMap::new();
        for t in all_tensors(graph) {
            let info = graph.info(t);
            values.insert(t, Tensor::zeros(gpu, &info.name, &info.shape));
        }
        let parameters: HashSet<TensorId> = graph.parameters().into_iter().collect();
        let mut saved_of = Vec::new();
        let mut forward = Vec::new();
        let mut forward_layers = Vec::new();
        for (ni, node) in graph.nodes().iter().enumerate() {
            let shapes: Vec<Vec<usize>> = node
                .inputs
                .iter()
                .map(|t| graph.shape(*t).to_vec())
                .collect();
            let saved: Vec<Tensor> = node
                .op
                .saved_shapes(&shapes)
                .iter()
                .map(|s| Tensor::zeros(gpu, "saved", s))
                .collect();
            let scratch: Vec<Tensor> = node
                .op
                .forward_scratch_shapes(&shapes)
                .iter()
                .map(|s| Tensor::zeros(gpu, "scratch", s))
                .collect();
            {
                let inputs: Vec<TensorRef> = node.inputs.iter().map(|t| values[t].view()).collect();
                let outputs: Vec<TensorRef> =
                    node.outputs.iter().map(|t| values[t].view()).collect();
                let sv: Vec<TensorRef> = saved.iter().map(|t| t.view()).collect();
                let fv: Vec<TensorRef> = scratch.iter().map(|t| t.view()).collect();
                let ctx = ForwardCtx {
                    gpu,
                    inputs: &inputs,
                    outputs: &outputs,
                    saved: &sv,
                    scratch: &fv,
                };
                forward.extend(node.op.forward(&ctx).with_context(|| {
                    format!("recording forward of {} (node {ni})", node.op.name())
                })?);
                forward_layers.resize(forward.len(), layer_of(graph, &parameters, node));
            }
            saved_of.push(saved);
            internal.extend(scratch);
        }

        let mut grads: HashMap<TensorId, Tensor> = HashMap::new();
        let mut backward = Vec::new();
        let mut backward_layers = Vec::new();
        if !seeds.is_empty() {
            let consumed: HashSet<TensorId> = graph
                .nodes()
                .iter()
                .flat_map(|n| n.inputs.iter().copied())
                .collect();
            for s in seeds {
                if consumed.contains(s) {
                    bail!(
                        "seed {} feeds another op; seed only final outputs",
                        graph.info(*s).name
                    );
                }
                grads.insert(*s, Tensor::zeros(gpu, "seed grad", graph.shape(*s)));
            }
            // needs: depends on a parameter through differentiable inputs.
            let mut needs: HashSet<TensorId> = graph.parameters().into_iter().collect();
            for node in graph.nodes() {
                if node
                    .inputs
                    .iter()
                    .enumerate()
                    .any(|(i, t)| node.op.differentiable_input(i) && needs.contains(t))
                {
                    needs.extend(node.outputs.iter().copied());
                }
            }
            for (ni, node) in graph.nodes().iter().enumerate().rev() {
                let wanted: Vec<bool> = node
                    .inputs
                    .iter()
                    .enumerate()
                    .map(|(i, t)| node.op.differentiable_input(i) && needs.contains(t))
                    .collect();
                if !wanted.iter().any(|&w| w) || !node.outputs.iter().any(|o| grads.contains_key(o))
                {
                    continue;
                }
                // Outputs nothing downstream reads get a zero gradient.
                let zero_grads: Vec<(TensorId, Tensor)> = node
                    .outputs
                    .iter()
                    .filter(|o| !grads.contains_key(o))
                    .map(|o| (*o, Tensor::zeros(gpu, "zero grad", graph.shape(*o))))
                    .collect();
                // First use (in reverse order) writes the gradient; later uses write a part that is added in.
                let mut fresh: Vec<(TensorId, Tensor)> = Vec::new();
                let mut targets: Vec<Option<Tensor>> = Vec::new();
                let mut parts: Vec<(TensorId, Tensor)> = Vec::new();
                for (i, t) in node.inputs.iter().enumerate() {
                    if !wanted[i] {
                        targets.push(None);
                    } else if grads.contains_key(t) || fresh.iter().any(|(f, _)| f == t) {
                        let part = Tensor::zeros(gpu, "grad part", graph.shape(*t));
                        parts.push((*t, part.clone()));
                        targets.push(Some(part));
                    } else {
                        let g = Tensor::zeros(
                            gpu,
                            &format!("grad({})", graph.info(*t).name),
                            graph.shape(*t),
                        );
                        fresh.push((*t, g.clone()));
                        targets.push(Some(g));
                    }
                }
                let shapes: Vec<Vec<usize>> = node
                    .inputs
                    .iter()
                    .map(|t| graph.shape(*t).to_vec())
                    .collect();
                let scratch: Vec<Tensor> = node
                    .op
                    .backward_scratch_shapes(&shapes)
                    .iter()
                    .map(|s| Tensor::zeros(gpu, "bscratch", s))
                    .collect();
                {
                    let inputs: Vec<TensorRef> =
                        node.inputs.iter().map(|t| values[t].view()).collect();
                    let outputs: Vec<TensorRef> =
                        node.outputs.iter().map(|t| values[t].view()).collect();
                    let grad_outputs: Vec<TensorRef> = node
                        .outputs
                        .iter()
                        .map(|o| {
                            grads
                                .get(o)
                                .or_else(|| zero_grads.iter().find(|(z, _)| z == o).map(|(_, t)| t))
                                .expect("every output has a gradient")
                                .view()
                        })
                        .collect();
                    let sv: Vec<TensorRef> = saved_of[ni].iter().map(|t| t.view()).collect();
                    let bv: Vec<TensorRef> = scratch.iter().map(|t| t.view()).collect();
                    let gi: Vec<Option<TensorRef>> = targets
                        .iter()
                        .map(|t| t.as_ref().map(|t| t.view()))
                        .collect();
                    let ctx = BackwardCtx {
                        gpu,
                        inputs: &inputs,
                        outputs: &outputs,
                        saved: &sv,
                        scratch: &bv,
                        grad_outputs: &grad_outputs,
                        grad_inputs: &gi,
                    };
                    backward.extend(node.op.backward(&ctx).with_context(|| {
                        format!("recording backward of {} (node {ni})", node.op.name())
                    })?);
                }
                grads.extend(fresh);
                for (t, part) in parts {
                    let g = &grads[&t];
                    backward.push(elementwise::unary(
                        gpu,
                        Unary::Accumulate(1.0),
                        g.numel(),
                        &part.buffer,
                        &g.buffer,
                    )?);
                    internal.push(part);
                }
                backward_layers.resize(backward.len(), layer_of(graph, &parameters, node));
                internal.extend(scratch);
                internal.extend(zero_grads.into_iter().map(|(_, t)| t));
            }
            for p in graph.parameters() {
                grads
                    .entry(p)
                    .or_insert_with(|| Tensor::zeros(gpu, "unused grad", graph.shape(p)));
            }
        }
        internal.extend(saved_of.into_iter().flatten());
        Ok(Self {
            values,
            grads,
            forward,
            backward,
            forward_layers,
            backward_layers,
            _internal: internal,
        })
    }

    pub fn value(&self, t: TensorId) -> &Tensor {
        &self.values[&t]
    }

    /// The gradient buffer of `t` (parameters, seeds and intermediate tensors on the gradient path).
    pub fn grad(&self, t: TensorId) -> Option<&Tensor> {
        self.grads.get(&t)
    }

    pub fn forward_dispatches(&self) -> &[Dispatch] {
        &self.forward
    }

    pub fn backward_dispatches(&self) -> &[Dispatch] {
        &self.backward
    }

    /// The layer of each forward dispatch (same order and length).
    pub fn forward_layers(&self) -> &[String] {
        &self.forward_layers
    }

    /// The layer of each backward dispatch (same order and length).
    pub fn backward_layers(&self) -> &[String] {
        &self.backward_layers
    }
}

/// Every tensor the executor will make (values, their gradients, saved and
/// scratch tensors) fits one buffer of this adapter: checked before any is
/// made, so that a batch too large is an error naming the tensor, not a
/// stop inside wgpu.
fn check_sizes(gpu: &Gpu, graph: &Graph) -> Result<()> {
    let bytes = |shape: &[usize]| 4 * shape.iter().product::<usize>() as u64;
    let hint = "use a smaller --batch or --seq-len";
    for t in all_tensors(graph) {
        let info = graph.info(t);
        gpu.check_buffer_bytes(
            bytes(&info.shape),
            &format!("tensor {} {:?} ({hint})", info.name, info.shape),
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
        {
            gpu.check_buffer_bytes(
                bytes(s),
                &format!("a {} buffer {s:?} ({hint})", node.op.name()),
            )?;
        }
    }
    Ok(())
}
