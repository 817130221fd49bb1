//! The device layer: adapter choice, device and limits, pipeline cache,
//! readback.

pub mod adapter;
pub mod allocated;
pub mod context;
pub mod info;
pub mod kernel;
pub mod param_layout;
pub mod pipeline_cache;
pub mod runtime_dir;

pub use context::Gpu;
pub use kernel::{Dispatch, KernelParams, KernelSpec};
pub use param_layout::{ParamFields, ParamScalar, ParamWord};
