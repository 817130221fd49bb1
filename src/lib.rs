//! uvo: a GPU compute engine on wgpu that trains and runs deep visual
//! odometry with calibrated uncertainty (the UVO method).
//!
//! Layers, bottom-up (see `DESIGN.md` of the project): `gpu` (device),
//! `tensor`, `ops` (WGSL kernels), `graph` (tape, autodiff, plans),
//! `reference` (f64 CPU oracle), `lie` (CPU SE(3)), and the application
//! layers above them.

pub mod files;
pub mod output_manifest;
pub mod gpu;
pub mod data;
pub mod lie;
pub mod tensor;
pub mod graph;
pub mod ops;
pub mod reference;
pub mod model;
pub mod eval;
pub mod posegraph;
pub mod bench;
pub mod infer;
pub mod train;
pub mod loopclose;
pub mod reproduce;
