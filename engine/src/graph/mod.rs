//! The graph layer: a tape of [`Op`]s on symbolic tensors with fixed
//! shapes, reverse-mode autodiff over it, and compilation into a [`Plan`]
//! (every buffer allocated once with reuse by liveness, every dispatch
//! recorded once, one submit per step).
//!
//! ```text
//! let mut g = Graph::new();
//! let x = g.input("x", &[batch, 8]);
//! let w = g.parameter("w", &[4, 8]);  let b = g.parameter("b", &[4]);
//! let y = g.linear(x, w, b)?;  let t = g.input("target", &[batch, 4]);
//! let loss = g.mse(y, t)?;
//! let plan = g.compile(&gpu, PlanOptions::training(loss, OptimizerSettings::sgd(0.1, 0.0)))?;
//! plan.write(w, &w0)?; ...
//! let l = plan.step(&[(x, &xs), (t, &ts)], &[loss])?;
//! ```

pub mod check;
pub mod liveness;
pub mod loss_evaluator;
pub mod optimizer;
pub mod plan;
pub mod schedule;
mod shorthands;
pub mod tape;

pub use crate::op::{BackwardCtx, ForwardCtx, Kept, Op, Shape};
pub use loss_evaluator::{LossEvaluator, LossValues};
pub use optimizer::{Optimizer, RecordedOptimizer};
pub use plan::{
    DispatchOrigin, MemoryReport, Part, PendingStep, Phase, Plan, PlanOptions, StepResults,
};
pub use tape::{Graph, TensorId, TensorKind};
