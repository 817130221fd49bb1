//! Datasets: the KITTI reader, the window sampler, the synthetic world and its flow.
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

#[path = "../data_support/mod.rs"]
mod data_support;

mod data_reader;
mod data_sampler;
mod synth_flow;
mod synth_shader;
mod synth_world;
