//! uvo: a GPU compute engine on wgpu that trains and runs deep visual
//! odometry with calibrated uncertainty (the UVO method).
//!
//! Layers, bottom-up: `gpu` (device), `tensor`, `ops` (WGSL kernels),
//! `graph` (tape, autodiff, plans), `model`, `data`, `train` / `infer`,
//! `eval`, `lie` (CPU SE(3)), `posegraph`, `loopclose`, `reproduce`,
//! `robot` (ROS 2 outputs of `uvo odometry`), `bench`; `reference` is the f64 CPU oracle the tests compare against.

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
/// The f64 CPU oracle of the kernels and losses, for tests and tools only:
/// no product module uses it (`tests/reference_is_test_only.rs`).
pub mod reference;
pub mod reproduce;
pub mod robot;
pub mod tensor;
pub mod train;

// The README's Rust blocks are compiled and run as doc tests, so its quick
// start cannot go stale.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
