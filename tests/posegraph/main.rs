//! Pose graphs and loop closure.
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

mod loopclose_gate;
mod loopclose_run;
mod posegraph_errors;
mod posegraph_g2o;
mod posegraph_loop_detect;
mod posegraph_solve;
