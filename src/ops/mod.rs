//! GPU operations, one op family per file (WGSL kernels under `shaders/`).

pub mod lstm;
