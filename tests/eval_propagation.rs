//! The first-order propagation used for the ellipses and the weighting
//! analysis: against Monte Carlo for small noise, and the weighting curve's
//! exact value for isotropic rotation noise.

mod eval_common;

use eval_common::{car_steps, diag_cov, draw};
use nalgebra::{Matrix6, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use uvo::eval::first_order_propagation::{global_covariances, position_covariance};
use uvo::eval::weighting::weighting_curve;
use uvo::lie::{pose_file::chain, se3, Pose};

#[test]
fn global_covariances_match_monte_carlo_for_small_noise() {
    let steps = car_steps(6);
    let gt = chain(&steps);
    let sigma = [0.004, 0.002, 0.006, 0.0008, 0.001, 0.0005];
    let cov = diag_cov(&sigma);
    let predicted = global_covariances(&gt, &vec![cov; steps.len()]);
    assert_eq!(predicted.len(), gt.len());
    assert_eq!(predicted[0], Matrix6::zeros());

    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let samples = 40000;
    let mut mc = Matrix6::zeros();
    let mut mc_pos = nalgebra::Matrix3::zeros();
    for _ in 0..samples {
        let noisy: Vec<Pose> = steps.iter().map(|t| se3::exp(&draw(&mut rng, &sigma)) * *t).collect();
        let end = *chain(&noisy).last().unwrap();
        let e = se3::log(&(end * gt.last().unwrap().inverse()));
        mc += e * e.transpose();
        let d: Vector3<f64> = end.t - gt.last().unwrap().t;
        mc_pos += d * d.transpose();
    }
    mc /= samples as f64;
    mc_pos /= samples as f64;
    let last = predicted.last().unwrap();
    let rel = (mc - last).norm() / last.norm();
    assert!(rel < 0.03, "relative difference {rel}");
    let pos = position_covariance(gt.last().unwrap(), last);
    let rel_pos = (mc_pos - pos).norm() / pos.norm();
    assert!(rel_pos < 0.03, "position relative difference {rel_pos}");
}

#[test]
fn isotropic_rotation_noise_loses_precision_as_one_over_the_window() {
    // The rotation block of a first-order chain is the sum of the rotated
    // step blocks: w sigma^2 I for isotropic steps, so |Sigma_pp^-1|^(1/3)
    // relative to one step is exactly 1/w.
    let steps = car_steps(200);
    let cov = diag_cov(&[0.01, 0.02, 0.03, 0.001, 0.001, 0.001]);
    let curve = weighting_curve(&steps, &vec![cov; 200], 12);
    assert_eq!(curve.len(), 12);
    assert_eq!(curve[0].translation, 1.0);
    for p in &curve {
        assert_eq!(p.windows, 200 - p.steps + 1);
        assert!((p.rotation - 1.0 / p.steps as f64).abs() < 1e-12, "{} at {}", p.rotation, p.steps);
        // Rotation noise leaks into translation: it loses weight at least as fast.
        assert!(p.translation <= 1.0 / p.steps as f64 + 1e-12);
    }
}
