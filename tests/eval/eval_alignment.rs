//! Umeyama alignment and the ATE / RPE built on it.

use crate::eval_common;
use eval_common::{car_steps, noisy_trajectory, SIGMA};
use nalgebra::{Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uvo::eval::ate::{ate_rmse, fit_alignment, Alignment};
use uvo::eval::rpe::one_frame_rpe;
use uvo::eval::umeyama::{umeyama, UmeyamaError};
use uvo::lie::{pose_file::chain, se3, so3, Pose};

fn random_points(n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            Vector3::new(
                rng.random_range(-50.0..50.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(0.0..300.0),
            )
        })
        .collect()
}

#[test]
fn umeyama_recovers_a_known_similarity_exactly() {
    let x = random_points(257, 1);
    let r = so3::exp(&Vector3::new(0.3, -1.1, 2.0));
    let t = Vector3::new(12.5, -3.0, 40.0);
    let s = 0.37;
    let y: Vec<Vector3<f64>> = x.iter().map(|p| r * p * s + t).collect();
    let fit = umeyama(&x, &y, true).unwrap();
    assert!((fit.scale - s).abs() < 1e-12, "scale {}", fit.scale);
    assert!((fit.r - r).abs().max() < 1e-12);
    assert!((fit.t - t).abs().max() < 1e-9);
    assert!((fit.r.determinant() - 1.0).abs() < 1e-12);
}

#[test]
fn umeyama_without_scale_recovers_a_rigid_motion_and_ignores_scale() {
    let x = random_points(101, 2);
    let r = so3::exp(&Vector3::new(-0.2, 0.5, 0.1));
    let t = Vector3::new(-1.0, 2.0, 3.0);
    let y: Vec<Vector3<f64>> = x.iter().map(|p| r * p + t).collect();
    let fit = umeyama(&x, &y, false).unwrap();
    assert_eq!(fit.scale, 1.0);
    assert!((fit.r - r).abs().max() < 1e-12);
    assert!((fit.t - t).abs().max() < 1e-9);
}

#[test]
fn umeyama_never_returns_a_reflection() {
    // A mirrored point set is best fitted by a reflection; Umeyama must still
    // return a proper rotation.
    let x = random_points(50, 3);
    let y: Vec<Vector3<f64>> = x.iter().map(|p| Vector3::new(-p.x, p.y, p.z)).collect();
    let fit = umeyama(&x, &y, true).unwrap();
    assert!((fit.r.determinant() - 1.0).abs() < 1e-12);
}

#[test]
fn umeyama_refuses_bad_inputs() {
    let x = random_points(5, 4);
    assert_eq!(
        umeyama(&x, &x[..4], false),
        Err(UmeyamaError::CountMismatch(5, 4))
    );
    assert_eq!(
        umeyama(&x[..2], &x[..2], false),
        Err(UmeyamaError::TooFewPoints(2))
    );
    let same = vec![Vector3::new(1.0, 2.0, 3.0); 10];
    assert_eq!(
        umeyama(
            &same,
            &x.iter().cycle().take(10).copied().collect::<Vec<_>>(),
            true
        ),
        Err(UmeyamaError::Degenerate)
    );
}

#[test]
fn ate_is_zero_after_aligning_a_similar_copy_and_known_without_alignment() {
    let gt = chain(&car_steps(400));
    let r = so3::exp(&Vector3::new(0.1, 0.7, -0.2));
    let t = Vector3::new(5.0, 1.0, -2.0);
    let s = 1.7;
    let est: Vec<Pose> = gt
        .iter()
        .map(|p| Pose::new(r * p.r, r * p.t * s + t))
        .collect();
    let sim = fit_alignment(&gt, &est, Alignment::Sim3).unwrap();
    assert!((sim.scale - 1.0 / s).abs() < 1e-12);
    assert!(ate_rmse(&gt, &est, &sim) < 1e-9);
    // SE(3) cannot undo the scale: the error stays.
    let rigid = fit_alignment(&gt, &est, Alignment::Se3).unwrap();
    assert!(ate_rmse(&gt, &est, &rigid) > 1.0);

    // A constant offset of 3 m, no alignment: ATE = 3 exactly.
    let shifted: Vec<Pose> = gt
        .iter()
        .map(|p| Pose::new(p.r, p.t + Vector3::new(0.0, 3.0, 0.0)))
        .collect();
    let none = fit_alignment(&gt, &shifted, Alignment::None).unwrap();
    assert!((ate_rmse(&gt, &shifted, &none) - 3.0).abs() < 1e-12);
}

#[test]
fn rpe_of_a_trajectory_against_itself_is_zero_and_of_known_steps_is_known() {
    let gt = chain(&car_steps(300));
    let rpe = one_frame_rpe(&gt, &gt);
    assert_eq!(rpe.steps, 300);
    assert!(rpe.trans_rmse_m < 1e-12 && rpe.rot_rmse_deg < 1e-5);

    // Each estimated step translates 0.1 m further along its own z and turns
    // 0.01 rad more about y: the one-frame error is exactly that.
    let extra = se3::exp(&Vector6::new(0.0, 0.0, 0.1, 0.0, 0.01, 0.0));
    let est_steps: Vec<Pose> = car_steps(300).iter().map(|t| *t * extra).collect();
    let est = chain(&est_steps);
    let rpe = one_frame_rpe(&gt, &est);
    let t_hand = (extra.t).norm();
    assert!((rpe.trans_mean_m - t_hand).abs() < 1e-12 && (rpe.trans_rmse_m - t_hand).abs() < 1e-12);
    assert!((rpe.rot_mean_deg - 0.01f64.to_degrees()).abs() < 1e-9);
}

#[test]
fn rpe_of_the_kitti_file_against_itself_is_zero_despite_its_rounding() {
    let gt = uvo::lie::pose_file::read_poses(&eval_common::kitti00("00_gt.txt")).unwrap();
    let rpe = one_frame_rpe(&gt, &gt);
    assert!(rpe.trans_rmse_m < 1e-12, "{}", rpe.trans_rmse_m);
    assert!(rpe.rot_rmse_deg < 1e-6, "{}", rpe.rot_rmse_deg);
    // acos of the trace would have read the 7-digit rounding as a rotation.
    let naive = gt.windows(2).map(|w| {
        let e = (w[0].inverse() * w[1]).inverse() * (w[0].inverse() * w[1]);
        so3::angle(&e.r).to_degrees()
    });
    assert!(naive.fold(0.0f64, f64::max) > 1e-3);
}

#[test]
fn rpe_rmse_matches_the_drawn_noise() {
    // With small Gaussian step errors, E[|t_E|^2] ~ sum of the three rho variances.
    let n = noisy_trajectory(20000, &SIGMA, 7);
    let rpe = one_frame_rpe(&n.gt, &n.est);
    let expected = (SIGMA[0].powi(2) + SIGMA[1].powi(2) + SIGMA[2].powi(2)).sqrt();
    assert!(
        (rpe.trans_rmse_m / expected - 1.0).abs() < 0.03,
        "{} vs {}",
        rpe.trans_rmse_m,
        expected
    );
}
