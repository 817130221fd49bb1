//! The tape: symbolic tensors with fixed shapes and the ops recorded on
//! them, in execution order. Nothing runs while recording; a [`Graph`] is
//! compiled into a [`crate::graph::Plan`] that owns the buffers.

use crate::op::{Op, Shape};
use anyhow::{bail, Context as _, Result};
use std::rc::Rc;

/// A tensor of a [`Graph`] (an index into it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TensorId(pub(crate) usize);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TensorKind {
    /// Written by the host before each step.
    Input,
    /// Trained: receives a gradient and the optimizer update.
    Parameter,
    /// Output `output` of node `node`.
    Computed { node: usize, output: usize },
}

#[derive(Clone, Debug)]
pub struct TensorInfo {
    pub name: String,
    pub shape: Shape,
    pub kind: TensorKind,
}

/// One recorded op application.
#[derive(Clone)]
pub struct Node {
    pub op: Rc<dyn Op>,
    pub inputs: Vec<TensorId>,
    pub outputs: Vec<TensorId>,
}

/// The tape.
#[derive(Clone, Default)]
pub struct Graph {
    pub(crate) tensors: Vec<TensorInfo>,
    pub(crate) nodes: Vec<Node>,
}

impl Graph {
    pub fn new() -> Self {
        Self::default()
    }

    fn add_tensor(&mut self, name: String, shape: Shape, kind: TensorKind) -> TensorId {
        self.tensors.push(TensorInfo { name, shape, kind });
        TensorId(self.tensors.len() - 1)
    }

    /// A tensor the host writes before each step (images, targets).
    pub fn input(&mut self, name: &str, shape: &[usize]) -> TensorId {
        self.add_tensor(name.to_string(), shape.to_vec(), TensorKind::Input)
    }

    /// A trained tensor (weights, biases).
    pub fn parameter(&mut self, name: &str, shape: &[usize]) -> TensorId {
        self.add_tensor(name.to_string(), shape.to_vec(), TensorKind::Parameter)
    }

    /// Records `op` on `inputs`; returns its outputs.
    pub fn apply(&mut self, op: impl Op + 'static, inputs: &[TensorId]) -> Result<Vec<TensorId>> {
        self.apply_rc(Rc::new(op), inputs)
    }

    /// Records an op with exactly one output.
    pub fn apply1(&mut self, op: impl Op + 'static, inputs: &[TensorId]) -> Result<TensorId> {
        let name = op.name();
        let outs = self.apply(op, inputs)?;
        match outs.as_slice() {
            [one] => Ok(*one),
            _ => bail!("op {name} has {} outputs, expected 1", outs.len()),
        }
    }

    pub fn apply_rc(&mut self, op: Rc<dyn Op>, inputs: &[TensorId]) -> Result<Vec<TensorId>> {
        for t in inputs {
            if t.0 >= self.tensors.len() {
                bail!(
                    "op {}: input {t:?} is not a tensor of this graph",
                    op.name()
                );
            }
        }
        let shapes: Vec<Shape> = inputs
            .iter()
            .map(|t| self.tensors[t.0].shape.clone())
            .collect();
        let out_shapes = op
            .output_shapes(&shapes)
            .with_context(|| format!("op {} on input shapes {shapes:?}", op.name()))?;
        let node = self.nodes.len();
        let outputs = out_shapes
            .into_iter()
            .enumerate()
            .map(|(output, shape)| {
                self.add_tensor(
                    format!("{}#{node}.{output}", op.name()),
                    shape,
                    TensorKind::Computed { node, output },
                )
            })
            .collect::<Vec<_>>();
        self.nodes.push(Node {
            op,
            inputs: inputs.to_vec(),
            outputs: outputs.clone(),
        });
        Ok(outputs)
    }

    pub fn shape(&self, t: TensorId) -> &[usize] {
        &self.tensors[t.0].shape
    }

    pub fn info(&self, t: TensorId) -> &TensorInfo {
        &self.tensors[t.0]
    }

    /// All parameters, in creation order.
    pub fn parameters(&self) -> Vec<TensorId> {
        (0..self.tensors.len())
            .map(TensorId)
            .filter(|t| self.tensors[t.0].kind == TensorKind::Parameter)
            .collect()
    }

    /// Number of tensors (inputs, parameters and computed ones).
    pub fn tensor_count(&self) -> usize {
        self.tensors.len()
    }

    /// Every tensor of the graph, in the order they were added.
    pub fn tensor_ids(&self) -> impl Iterator<Item = TensorId> {
        (0..self.tensors.len()).map(TensorId)
    }

    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }
}
