//! uvo: a GPU compute engine on wgpu that trains and runs deep visual
//! odometry with calibrated uncertainty (the UVO method).
//!
//! Layers, bottom-up (see `DESIGN.md` of the project): `gpu` (device),
//! `tensor`, `ops` (WGSL kernels), `graph` (tape, autodiff, plans),
//! `reference` (f64 CPU oracle), `lie` (CPU SE(3)), and the application
//! layers above them.

pub mod bench;
pub mod data;
pub mod eval;
pub mod files;
pub mod gpu;
pub mod graph;
pub mod infer;
pub mod lie;
pub mod loopclose;
pub mod model;
pub mod ops;
pub mod output_manifest;
pub mod posegraph;
pub mod reference;
pub mod reproduce;
pub mod tensor;
pub mod train;
