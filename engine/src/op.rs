//! The [`Op`] trait: how an operation takes part in a graph. It sits below
//! both `ops` (whose op families implement it beside their launch code:
//! LSTM, dropout, the UVO loss, ...) and `graph` (which records them with
//! `Graph::apply` and does shapes, buffers, liveness, gradient accumulation
//! and the plan), so that neither names the other's layer upwards.
//!
//! Contract (the graph relies on it):
//! - Shapes are fixed when the op is recorded: `output_shapes` validates the
//!   input shapes (return an error naming the op and the bad shape) and gives
//!   the output shapes. A scalar is shape `[1]`.
//! - `forward` returns dispatches that write every output completely. It may
//!   read the inputs and write the `saved` buffers (kept alive from forward
//!   until backward: gates, masks, normalisers...) and the `scratch` buffers
//!   (live only during this op's forward).
//! - `backward` returns dispatches that OVERWRITE (never accumulate into)
//!   every `grad_inputs[i]` that is `Some`; `None` means nobody needs that
//!   gradient (skip it). `grad_outputs` are always given (zero-filled for an
//!   output nothing depends on). Saved buffers, and the inputs and outputs
//!   the op declares with `backward_uses_input` / `backward_uses_output`
//!   (all, by default), still hold the forward values; an undeclared one
//!   may already hold other data: use only its shape and never bind it.
//!   Backward scratch is live only during this backward.
//!   When one tensor feeds several ops, the graph sums their contributions.
//! - Buffers may be LARGER than the tensor (planned buffers are shared by
//!   tensors whose lifetimes do not overlap): take sizes from the shapes,
//!   never from `arrayLength`. Two different tensors passed to one op never
//!   share a buffer, so a dispatch may bind them read and read-write at once.
//! - Dispatches are recorded once and replayed every step: put everything
//!   that varies per step in buffers, not in the uniform parameters.
//! - Nothing here may read back to the CPU or allocate per step; allocating
//!   small constant buffers while recording (e.g. a dummy binding) is fine.
//! - `kept` is this node's slot in the plan being recorded: what its
//!   `forward` leaves there (e.g. the conv2d's packed input, op scratch its
//!   own dispatches write) its `backward`, recorded later in the same plan,
//!   may take up. Each plan has its own slots, so a plan never reads what
//!   another plan's forward recorded.

use crate::gpu::{Dispatch, Gpu};
use crate::tensor::TensorRef;
use anyhow::Result;
use std::any::Any;
use std::cell::RefCell;

pub type Shape = Vec<usize>;

/// A node's slot for what its forward hands to its backward within one plan.
pub type Kept = RefCell<Option<Box<dyn Any>>>;

/// Buffers handed to [`Op::forward`].
pub struct ForwardCtx<'a> {
    pub gpu: &'a Gpu,
    pub inputs: &'a [TensorRef<'a>],
    pub outputs: &'a [TensorRef<'a>],
    pub saved: &'a [TensorRef<'a>],
    pub scratch: &'a [TensorRef<'a>],
    pub kept: &'a Kept,
}

/// Buffers handed to [`Op::backward`].
pub struct BackwardCtx<'a> {
    pub gpu: &'a Gpu,
    pub inputs: &'a [TensorRef<'a>],
    pub outputs: &'a [TensorRef<'a>],
    pub saved: &'a [TensorRef<'a>],
    pub scratch: &'a [TensorRef<'a>],
    pub grad_outputs: &'a [TensorRef<'a>],
    pub grad_inputs: &'a [Option<TensorRef<'a>>],
    pub kept: &'a Kept,
}

/// One differentiable operation with fixed shapes.
pub trait Op {
    /// A short name for errors and dispatch listings, e.g. `"linear"`.
    fn name(&self) -> &'static str;

    /// Checks the input shapes and returns the output shapes.
    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>>;

    /// Buffers the forward fills for the backward (live forward..backward).
    fn saved_shapes(&self, _inputs: &[Shape]) -> Vec<Shape> {
        Vec::new()
    }

    /// Temporary buffers of the forward alone.
    fn forward_scratch_shapes(&self, _inputs: &[Shape]) -> Vec<Shape> {
        Vec::new()
    }

    /// Temporary buffers of the backward alone.
    fn backward_scratch_shapes(&self, _inputs: &[Shape]) -> Vec<Shape> {
        Vec::new()
    }

    /// Whether input `i` can carry a gradient (false e.g. for indices or
    /// targets); the graph then never asks for it.
    fn differentiable_input(&self, _i: usize) -> bool {
        true
    }

    /// Whether the backward reads the forward value of input `i`. Saying
    /// false lets the planner reuse that buffer earlier.
    fn backward_uses_input(&self, _i: usize) -> bool {
        true
    }

    /// Whether the backward reads the forward value of output `i`.
    fn backward_uses_output(&self, _i: usize) -> bool {
        true
    }

    fn forward(&self, ctx: &ForwardCtx) -> Result<Vec<Dispatch>>;

    fn backward(&self, ctx: &BackwardCtx) -> Result<Vec<Dispatch>>;
}
