//! 4th-order SE(3) covariance compounding: the A1 and B terms against their
//! exact expectations, Monte Carlo against the 2nd and 4th order results for
//! a sweep of noise scales, and exp/log round trips near 0 and pi.
//! Run with `--nocapture` to see the Monte Carlo figures.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use uvo::lie::compound::{self, a_matrix, b_matrix, block, dbl2, Order};
use uvo::lie::{se3, so3, Pose};

fn random_spd(rng: &mut ChaCha8Rng) -> Matrix6<f64> {
    let m = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
    m * m.transpose() + Matrix6::identity() * 0.1
}

fn random_vec6(rng: &mut ChaCha8Rng, scale: f64) -> Vector6<f64> {
    Vector6::from_fn(|_, _| rng.random_range(-scale..scale))
}

fn unit(i: usize) -> Vector6<f64> {
    let mut u = Vector6::zeros();
    u[i] = 1.0;
    u
}

fn rel_err(a: &Matrix6<f64>, b: &Matrix6<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

#[test]
fn a1_equals_its_exact_expectation() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..5 {
        let s1 = random_spd(&mut rng);
        let cross = block(&s1, 0, 1);
        assert!(
            (cross - cross.transpose()).norm() > 0.1,
            "test needs a non-symmetric cross block"
        );
        // E[e^ e^] with e = sum_i e_i u_i: sum_ij S1_ij u_i^ u_j^.
        let mut exact = Matrix6::zeros();
        for i in 0..6 {
            for j in 0..6 {
                exact += se3::curly_wedge(&unit(i)) * se3::curly_wedge(&unit(j)) * s1[(i, j)];
            }
        }
        let a1 = a_matrix(&s1);
        assert!(
            (a1 - exact).norm() < 1e-12 * exact.norm(),
            "A1 {a1} vs {exact}"
        );
    }
}

#[test]
fn b_equals_its_exact_expectation_with_non_symmetric_cross_blocks() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..5 {
        let s1 = random_spd(&mut rng);
        let s2 = random_spd(&mut rng);
        let mut exact = Matrix6::zeros();
        for i in 0..6 {
            for j in 0..6 {
                exact += se3::curly_wedge(&unit(i))
                    * s2
                    * se3::curly_wedge(&unit(j)).transpose()
                    * s1[(i, j)];
            }
        }
        let b = b_matrix(&s1, &s2);
        assert!(
            (b - exact).norm() < 1e-12 * exact.norm(),
            "B {b} vs {exact}"
        );
        // The variant with <<S1_rp, S2_pp>> in B_rp is measurably wrong here,
        // so this test can tell the two apart.
        let (s1rp, s1pp) = (block(&s1, 0, 1), block(&s1, 1, 1));
        let (s2rp, s2pp) = (block(&s2, 0, 1), block(&s2, 1, 1));
        let wrong_rp = dbl2(&s1pp, &s2rp.transpose()) + dbl2(&s1rp, &s2pp);
        let exact_rp: Matrix3<f64> = block(&exact, 0, 1);
        assert!((wrong_rp - exact_rp).norm() > 1e-3 * exact_rp.norm());
    }
}

#[test]
fn compounding_is_symmetric_and_second_order_is_the_jacobian_sum() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let s1 = random_spd(&mut rng) * 0.01;
    let s2 = random_spd(&mut rng) * 0.01;
    let t1 = se3::exp(&random_vec6(&mut rng, 1.0));
    let c4 = compound::compound(&s1, &s2, &t1, Order::Fourth);
    assert!((c4 - c4.transpose()).norm() < 1e-15 * c4.norm().max(1.0) * 10.0);
    let ad = t1.adjoint();
    let c2 = compound::compound(&s1, &s2, &t1, Order::Second);
    assert!((c2 - (s1 + ad * s2 * ad.transpose())).norm() < 1e-14);
}

/// Sampled second moment of the compound perturbation, plain and with the
/// linear part `e1 + Ad e2` as a control variate (its second moment is known
/// exactly), which removes most of the sampling noise at small scales.
struct MonteCarlo {
    plain: Matrix6<f64>,
    control_variate: Matrix6<f64>,
}

fn monte_carlo(
    s1: &Matrix6<f64>,
    s2: &Matrix6<f64>,
    t1: &Pose,
    t2: &Pose,
    n: usize,
    seed: u64,
) -> MonteCarlo {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let l1 = s1.cholesky().unwrap().l();
    let l2 = s2.cholesky().unwrap().l();
    let ad = t1.adjoint();
    let mean_inv = (t1 * t2).inverse();
    let mut m = Matrix6::zeros();
    let mut m_lin = Matrix6::zeros();
    for _ in 0..n {
        let z1 = Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
        let z2 = Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
        let e1 = l1 * z1;
        let e2 = l2 * z2;
        let sample = se3::exp(&e1) * *t1 * se3::exp(&e2) * *t2 * mean_inv;
        let xi = se3::log(&sample);
        let lin = e1 + ad * e2;
        m += xi * xi.transpose();
        m_lin += lin * lin.transpose();
    }
    let plain = m / n as f64;
    let lin_exact = s1 + ad * s2 * ad.transpose();
    MonteCarlo {
        plain,
        control_variate: plain - m_lin / n as f64 + lin_exact,
    }
}

#[test]
fn monte_carlo_fourth_order_beats_second_order_and_both_converge() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let base1 = random_spd(&mut rng);
    let base2 = random_spd(&mut rng);
    let t1 = se3::exp(&Vector6::new(1.0, -0.5, 0.8, 0.3, -0.6, 0.4));
    let t2 = se3::exp(&Vector6::new(-0.4, 0.9, 0.2, -0.2, 0.5, 0.7));
    let n = 200_000;
    let scales = [0.4, 0.2, 0.1, 0.05];
    let mut last: Option<(f64, f64)> = None;
    println!("Monte Carlo, {n} samples, relative Frobenius error vs sampled second moment");
    println!("scale | 2nd (plain) | 4th (plain) | 2nd (control variate) | 4th (control variate)");
    for (k, &scale) in scales.iter().enumerate() {
        let s1 = base1 * (scale * scale);
        let s2 = base2 * (scale * scale);
        let mc = monte_carlo(&s1, &s2, &t1, &t2, n, 100 + k as u64);
        let c2 = compound::compound(&s1, &s2, &t1, Order::Second);
        let c4 = compound::compound(&s1, &s2, &t1, Order::Fourth);
        let (e2p, e4p) = (rel_err(&c2, &mc.plain), rel_err(&c4, &mc.plain));
        let (e2, e4) = (
            rel_err(&c2, &mc.control_variate),
            rel_err(&c4, &mc.control_variate),
        );
        println!("{scale:5} | {e2p:.3e} | {e4p:.3e} | {e2:.3e} | {e4:.3e}");
        assert!(
            e4 < e2,
            "scale {scale}: 4th order ({e4:.3e}) not closer than 2nd ({e2:.3e})"
        );
        if let Some((p2, p4)) = last {
            assert!(
                e2 < p2 && e4 < p4,
                "scale {scale}: errors did not shrink ({e2:.3e} vs {p2:.3e}, {e4:.3e} vs {p4:.3e})"
            );
        }
        last = Some((e2, e4));
    }
}

fn random_axis(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let v = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    v / v.norm()
}

#[test]
fn exp_log_round_trips_near_zero_and_pi() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pi = std::f64::consts::PI;
    let angles = [
        0.0,
        1e-12,
        1e-8,
        1e-6,
        0.99e-5,
        1.01e-5,
        1e-4,
        1e-3,
        0.1,
        1.0,
        2.5,
        pi - 1e-2,
        pi - 1.01e-3,
        pi - 0.99e-3,
        pi - 1e-5,
        pi - 1e-8,
        pi,
    ];
    for &t in &angles {
        for _ in 0..20 {
            let axis = random_axis(&mut rng);
            let phi = axis * t;
            let r = so3::exp(&phi);
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
            let back = so3::log(&r);
            // At exactly pi both signs of the axis are the same rotation.
            assert!(
                (so3::exp(&back) - r).norm() < 1e-9,
                "angle {t}: exp(log R) != R"
            );
            if t < pi - 1e-6 {
                assert!(
                    (back - phi).norm() < 1e-9 * t.max(1.0),
                    "angle {t}: log(exp phi) = {back} vs {phi}"
                );
            }
            let rho = Vector3::from_fn(|_, _| rng.random_range(-2.0..2.0));
            let xi = se3::join(&rho, &phi);
            let pose = se3::exp(&xi);
            let xi_back = se3::log(&pose);
            let again = se3::exp(&xi_back);
            assert!(
                (again.r - pose.r).norm() < 1e-9 && (again.t - pose.t).norm() < 1e-7,
                "angle {t}: SE(3) exp(log T) != T"
            );
            if t < pi - 1e-3 {
                assert!(
                    (xi_back - xi).norm() < 1e-8,
                    "angle {t}: SE(3) log(exp xi) = {xi_back} vs {xi}"
                );
                let jj = se3::left_jacobian(&xi) * se3::left_jacobian_inv(&xi);
                assert!(
                    (jj - Matrix6::identity()).norm() < 1e-8,
                    "angle {t}: J J^-1 != I"
                );
            }
        }
    }
}

#[test]
fn propagate_matches_pairwise_compounding_and_starts_at_zero() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let rel: Vec<Pose> = (0..4)
        .map(|_| se3::exp(&random_vec6(&mut rng, 0.5)))
        .collect();
    let covs: Vec<Matrix6<f64>> = (0..4).map(|_| random_spd(&mut rng) * 1e-3).collect();
    let p0 = se3::exp(&random_vec6(&mut rng, 1.0));
    let mut global = vec![p0];
    for t in &rel {
        let next = *global.last().unwrap() * *t;
        global.push(next);
    }
    let out = compound::propagate(&global, &covs, Order::Fourth);
    assert_eq!(out.len(), 5);
    assert_eq!(out[0], Matrix6::zeros());
    // Step 1 from a certain P_0: Ad(P_0) C_1 Ad(P_0)^T exactly.
    let ad0 = p0.adjoint();
    assert!((out[1] - ad0 * covs[0] * ad0.transpose()).norm() < 1e-15);
    let expect2 = compound::compound(&out[1], &covs[1], &global[1], Order::Fourth);
    assert!((out[2] - expect2).norm() < 1e-15);
}

/// The smallest eigenvalue over the largest |eigenvalue|.
fn definiteness_ratio(m: &Matrix6<f64>) -> f64 {
    let eig = nalgebra::SymmetricEigen::new(*m).eigenvalues;
    eig.min() / eig.iter().fold(0.0f64, |a, &e| a.max(e.abs()))
}

/// Steps as uncertain as an untrained network's (rotation std of about a
/// radian, translation std of metres, as the micro demo's 3-second model
/// gives): the plain 4th-order series leaves the semi-definite cone, which
/// `uvo demo` once wrote to a global covariance file that `uvo eval` then
/// refused. The propagated chain stays a covariance, its file reads back,
/// and steps where the series is fine keep the 4th order.
#[test]
fn propagate_keeps_very_uncertain_chains_semi_definite() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let n = 40;
    let rel: Vec<Pose> = (0..n)
        .map(|_| se3::exp(&random_vec6(&mut rng, 0.8)))
        .collect();
    let scale = Matrix6::from_diagonal(&Vector6::new(3.0, 3.0, 3.0, 0.9, 0.9, 0.9));
    let covs: Vec<Matrix6<f64>> = (0..n)
        .map(|_| scale * random_spd(&mut rng) * scale)
        .collect();
    let mut global = vec![Pose::identity()];
    for t in &rel {
        let next = *global.last().unwrap() * *t;
        global.push(next);
    }
    let out = compound::propagate(&global, &covs, Order::Fourth);
    let mut series_left = 0;
    let mut series_kept = 0;
    for i in 1..out.len() {
        let series = compound::compound(&out[i - 1], &covs[i - 1], &global[i - 1], Order::Fourth);
        let second = compound::compound(&out[i - 1], &covs[i - 1], &global[i - 1], Order::Second);
        if definiteness_ratio(&series) < -1e-9 {
            series_left += 1;
            assert!(
                (out[i] - second).norm() <= 1e-12 * second.norm(),
                "frame {i}: an indefinite series step keeps the 2nd order"
            );
        } else {
            series_kept += 1;
            assert!(
                (out[i] - series).norm() <= 1e-12 * series.norm(),
                "frame {i}: a semi-definite series step keeps the 4th order"
            );
        }
        assert!(
            definiteness_ratio(&out[i]) >= -1e-9,
            "frame {i}: ratio {}",
            definiteness_ratio(&out[i])
        );
    }
    eprintln!("indefinite series steps {series_left}, kept {series_kept}");
    assert!(
        series_left > 0,
        "the test needs steps where the series fails"
    );
    assert!(
        series_kept > 0,
        "the test needs steps where the series holds"
    );
    let text = uvo::lie::covariance_file::format_covariances(&out);
    uvo::lie::covariance_file::parse_covariance_lines(
        &text,
        std::path::Path::new("global_cov.txt"),
        uvo::lie::covariance_file::Definiteness::SemiDefinite,
    )
    .expect("the propagated covariances read back");
}
