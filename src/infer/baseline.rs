//! The mean-motion baseline: every step predicted as the mean relative pose
//! of the training sequences (mean in the tangent space, `exp(mean log T_i)`).

use crate::lie::pose_file::chain;
use crate::lie::{se3, Pose};
use anyhow::{bail, Result};
use nalgebra::Vector6;

pub fn mean_relative_pose(training_trajectories: &[Vec<Pose>]) -> Result<Pose> {
    let mut sum = Vector6::zeros();
    let mut n = 0usize;
    for poses in training_trajectories {
        for w in poses.windows(2) {
            sum += se3::log(&w[0].inverse().compose(&w[1]));
            n += 1;
        }
    }
    if n == 0 {
        bail!("mean-motion baseline: the training sequences have no steps");
    }
    Ok(se3::exp(&(sum / n as f64)))
}

/// A trajectory of `frames` poses, frame 0 identity, every step `step`.
pub fn constant_motion_trajectory(step: &Pose, frames: usize) -> Vec<Pose> {
    chain(&vec![*step; frames.saturating_sub(1)])
}
