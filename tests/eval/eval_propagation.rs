//! The propagation used for the ellipses and the weighting analysis (the
//! 4th-order compounding of `lie::compound`): against Monte Carlo for small
//! noise, and the weighting curve's exact value for isotropic rotation noise.

use crate::eval_common;
use eval_common::{car_steps, diag_cov, draw};
use nalgebra::{Matrix6, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use uvo::eval::position_covariance::position_covariance;
use uvo::eval::weighting::weighting_curve;
use uvo::lie::compound::{propagate, Order};
use uvo::lie::{pose_file::chain, se3, Pose};

#[test]
fn global_covariances_match_monte_carlo_for_small_noise() {
    let steps = car_steps(6);
    let gt = chain(&steps);
    let sigma = [0.004, 0.002, 0.006, 0.0008, 0.001, 0.0005];
    let cov = diag_cov(&sigma);
    let predicted = propagate(&gt, &vec![cov; steps.len()], Order::Fourth);
    assert_eq!(predicted.len(), gt.len());
    assert_eq!(predicted[0], Matrix6::zeros());

    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let samples = 40000;
    let mut mc = Matrix6::zeros();
    let mut mc_pos = nalgebra::Matrix3::zeros();
    for _ in 0..samples {
        let noisy: Vec<Pose> = steps
            .iter()
            .map(|t| se3::exp(&draw(&mut rng, &sigma)) * *t)
            .collect();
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
fn isotropic_rotation_noise_follows_the_fourth_order_recursion() {
    // With isotropic rotation blocks `v I` and `s I` the rotation block of
    // the 4th-order compounding only sees the rotation blocks: the A terms
    // add `-2 v s / 3 I` and the B term `v s / 2 I`, so a window's block
    // obeys `v_w = v_{w-1} + s - v_{w-1} s / 6`, and |Sigma_pp^-1|^(1/3)
    // relative to one step is `s / v_w` (a little above first order's 1/w).
    let steps = car_steps(200);
    let s = 0.03f64 * 0.03;
    let cov = diag_cov(&[0.01, 0.02, 0.03, 0.03, 0.03, 0.03]);
    let curve = weighting_curve(&steps, &vec![cov; 200], 12);
    assert_eq!(curve.len(), 12);
    assert_eq!(curve[0].translation, 1.0);
    let mut v = s;
    for p in &curve {
        if p.steps > 1 {
            v = v + s - v * s / 6.0;
        }
        assert_eq!(p.windows, 200 - p.steps + 1);
        assert!(
            (p.rotation - s / v).abs() < 1e-12,
            "{} at {}, expected {}",
            p.rotation,
            p.steps,
            s / v
        );
        if p.steps > 1 {
            assert!(
                p.rotation > 1.0 / p.steps as f64,
                "4th order differs from first"
            );
        }
        // Rotation noise leaks into translation: it loses weight faster.
        assert!(p.translation <= p.rotation + 1e-12);
    }
}
