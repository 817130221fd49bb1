//! uvo: a GPU compute engine on wgpu that trains and runs deep visual
//! odometry with calibrated uncertainty (the UVO method).
//!
//! Layers, bottom-up: the engine crate `uvo-engine` (`gpu`, `tensor`, `ops`:
//! WGSL kernels, `graph`: tape, autodiff, plans), then `model`, `data`, `train` / `infer`,
//! `eval`, `lie` (CPU SE(3)), `posegraph`, `loopclose`, `reproduce`,
//! `bench`; `reference` is the f64 CPU oracle the tests compare against.

// The engine's layers, re-exported so that `uvo::gpu`, `uvo::ops`, ... name
// what they named before the engine became a crate of its own.
pub use uvo_engine::{files, gpu, graph, kernel_params, ops, tensor};

pub mod bench;
pub mod data;
pub mod eval;
pub mod infer;
pub mod lie;
pub mod loopclose;
pub mod loss_file;
pub mod model;
pub mod output_manifest;
pub mod posegraph;
/// The f64 CPU oracle of the kernels and losses, for tests and tools only:
/// no product module uses it (`tests/reference_is_test_only.rs`).
pub mod reference;
pub mod reproduce;
pub mod train;

// The README's Rust blocks are compiled and run as doc tests, so its quick
// start cannot go stale.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
