//! Helpers shared by the eval tests: synthetic trajectories with errors drawn
//! from known Gaussians, and scratch folders.
#![allow(dead_code)]

use nalgebra::{Matrix6, Vector3, Vector6};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::path::PathBuf;
use uvo::lie::{pose_file::chain, se3, so3, Pose};

pub fn kitti00(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/kitti00")
        .join(name)
}

/// A fresh, empty scratch folder under the target dir (unique per test).
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A car-like ground truth: 1 m steps forward (z) with a slow, varying yaw.
pub fn car_steps(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|i| {
            let yaw = 0.02 * (i as f64 * 0.01).sin();
            Pose::new(
                so3::exp(&Vector3::new(0.0, yaw, 0.0)),
                Vector3::new(0.0, 0.0, 1.0),
            )
        })
        .collect()
}

/// Standard deviations per axis `[rho; phi]` used by the synthetic tests.
pub const SIGMA: [f64; 6] = [0.02, 0.01, 0.05, 0.002, 0.004, 0.001];

/// Draws `eps ~ N(0, diag(sigma^2))`.
pub fn draw(rng: &mut ChaCha8Rng, sigma: &[f64; 6]) -> Vector6<f64> {
    Vector6::from_fn(|a, _| {
        let z: f64 = StandardNormal.sample(rng);
        z * sigma[a]
    })
}

/// Ground truth and an estimate whose step `i` is `exp(eps_i^) T_gt_i`, so
/// the left error `log(That Tgt^-1)` of each step is exactly `eps_i`.
pub struct Noisy {
    pub gt: Vec<Pose>,
    pub est: Vec<Pose>,
    pub eps: Vec<Vector6<f64>>,
}

pub fn noisy_trajectory(steps: usize, sigma: &[f64; 6], seed: u64) -> Noisy {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gt_steps = car_steps(steps);
    let eps: Vec<Vector6<f64>> = (0..steps).map(|_| draw(&mut rng, sigma)).collect();
    let est_steps: Vec<Pose> = gt_steps
        .iter()
        .zip(&eps)
        .map(|(t, e)| se3::exp(e) * *t)
        .collect();
    Noisy {
        gt: chain(&gt_steps),
        est: chain(&est_steps),
        eps,
    }
}

pub fn diag_cov(sigma: &[f64; 6]) -> Matrix6<f64> {
    Matrix6::from_fn(|i, j| if i == j { sigma[i] * sigma[i] } else { 0.0 })
}

/// A covariance file line: 21 numbers, upper triangle, row-major.
pub fn cov_line(m: &Matrix6<f64>) -> String {
    uvo::eval::covariance_file::upper_triangle(m)
        .iter()
        .map(|v| format!("{v:.12e}"))
        .collect::<Vec<_>>()
        .join(" ")
}
