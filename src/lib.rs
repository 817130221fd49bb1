//! uvo: a GPU compute engine on wgpu that trains and runs deep visual
//! odometry with calibrated uncertainty (the UVO method).
//!
//! Layers, bottom-up: the engine crate `uvo-engine` (`gpu`, `tensor`, `ops`:
//! WGSL kernels, `graph`: tape, autodiff, plans), then `model`, `data`, `train` / `infer`,
//! `eval`, `lie` (CPU SE(3)), `posegraph`, `loopclose`, `reproduce`,
//! `robot` (ROS 2 outputs of `uvo odometry`), `bench`; `reference` is the f64 CPU oracle the tests compare against.

// The engine's layers, re-exported so that `uvo::gpu`, `uvo::ops`, ... name
// what they named before the engine became a crate of its own.
pub use uvo_engine::{files, gpu, graph, kernel_params, ops, shaders, tensor};

// What a robot runs: the model, its data, the streaming `Odometry` and its
// ROS 2 outputs (`cargo build --no-default-features` builds these alone).
pub mod data;
pub mod infer;
pub mod lie;
pub mod model;
pub mod output_manifest;
pub mod robot;

// Everything above it, behind the default feature `full`: training,
// evaluation and its figures, pose graphs, loop closure, the reproduction,
// benchmarks and the f64 oracle (with clap, plotters, faer and indicatif).
#[cfg(feature = "full")]
pub mod bench;
#[cfg(feature = "full")]
pub mod eval;
#[cfg(feature = "full")]
pub mod loopclose;
#[cfg(feature = "full")]
pub mod loss_file;
#[cfg(feature = "full")]
pub mod posegraph;
/// The f64 CPU oracle of the kernels and losses, for tests and tools only:
/// no product module uses it (`tests/house/reference_is_test_only.rs`).
#[cfg(feature = "full")]
pub mod reference;
#[cfg(feature = "full")]
pub mod reproduce;
#[cfg(feature = "full")]
pub mod train;

// The README's Rust blocks are compiled and run as doc tests, so its quick
// start cannot go stale.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
