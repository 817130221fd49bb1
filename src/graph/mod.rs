//! The graph layer: a tape of [`Op`]s on symbolic tensors with fixed
//! shapes, reverse-mode autodiff over it, and compilation into a [`Plan`]
//! (every buffer allocated once with reuse by liveness, every dispatch
//! recorded once, one submit per step).

pub mod op;

pub use op::{BackwardCtx, ForwardCtx, Op, Shape};
