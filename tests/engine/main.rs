//! The engine: kernels against the f64 reference, the graph and its plans, the optimizer, shader validation and the GEMM generator.
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

mod batch_norm;
mod conv2d;
mod conv2d_tune;
mod device_smoke;
mod engine_graph;
mod engine_kernels;
mod flow_ops;
mod generated_gemm;
mod lstm;
mod optim;
mod optim_dropout;
mod shaders_validate;
#[path = "../tolerance/mod.rs"]
mod tolerance;
