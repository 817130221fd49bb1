//! The networks, their checkpoints (old ones included), streaming inference and recalibration.
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

#[path = "../tolerance/mod.rs"]
mod tolerance;
#[path = "../train_support/mod.rs"]
mod train_support;

mod batch_norm_refresh;
mod checkpoints_from_before_the_plan;
mod flow_network;
mod infer_stream;
mod model_checkpoint;
mod model_cli;
mod model_network;
mod recalibrate;
