//! Faults: kills, full disks, races, locks, planted links, bounds and bad input.
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

#[path = "../faults_support/mod.rs"]
mod faults_support;
#[path = "../train_support/mod.rs"]
mod train_support;

mod faults;
mod faults_outputs;
