//! Evaluation: the KITTI metric, alignment, calibration and consistency, propagation, the command.
//!
//! One test binary per layer: each binary links the whole crate, which
//! dominates the build on two cores.

#[path = "../eval_common/mod.rs"]
mod eval_common;

mod eval_alignment;
mod eval_bad_input;
mod eval_calibration;
mod eval_cli;
mod eval_huge_covariances;
mod eval_kitti_metric;
mod eval_lag_correlation;
mod eval_propagation;
mod propagate_cli;
