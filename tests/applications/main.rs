//! The applications: the reproduction, the demo, the robot interfaces and the benchmarks.
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

mod bench_harness;
mod bench_profile;
mod demo_report;
mod reproduce_pipeline;
mod robot;
