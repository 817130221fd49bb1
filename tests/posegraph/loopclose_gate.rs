//! The loop-closure pieces that need no GPU, on hand-made poses and
//! covariances: the chi-square(6) quantile, the odometry span between two
//! frames, the consistency gate, the edge information, the loop file, and
//! the pose graph closing a drifting loop.

use nalgebra::{Matrix6, Vector3, Vector6};
use uvo::lie::compound::{compound, Order};
use uvo::lie::pose_file::chain;
use uvo::lie::{se3, Pose};
use uvo::loopclose::chi_square::{cdf6, quantile6};
use uvo::loopclose::edges::{build_graph, fixed_covariance, information_of, EdgeWeights, LoopEdge};
use uvo::loopclose::gate::{odometry_between, LoopGate, Verdict};
use uvo::loopclose::loop_file::{read_loops, write_loops};
use uvo::loopclose::table::score_row;
use uvo::posegraph::alignment::aligned_ate;
use uvo::posegraph::{optimize, SolverOptions};

fn xi(v: [f64; 6]) -> Vector6<f64> {
    Vector6::from_row_slice(&v)
}

fn diag(v: [f64; 6]) -> Matrix6<f64> {
    Matrix6::from_diagonal(&xi(v))
}

/// A symmetric positive definite covariance with cross terms.
fn full_covariance() -> Matrix6<f64> {
    let a = Matrix6::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 * 0.01 - 0.02);
    a * a.transpose() + diag([0.04, 0.02, 0.09, 1e-4, 4e-4, 2e-4])
}

#[test]
fn chi_square_quantiles_match_the_tables() {
    // Published values of the chi-square(6) quantiles.
    for (p, x) in [
        (0.5, 5.348121),
        (0.95, 12.591587),
        (0.99, 16.811894),
        (0.999, 22.457744),
    ] {
        let q = quantile6(p).unwrap();
        assert!((q - x).abs() < 1e-5, "p {p}: {q} vs {x}");
        assert!((cdf6(q) - p).abs() < 1e-12);
    }
    assert!(quantile6(0.0).is_none() && quantile6(1.0).is_none() && quantile6(f64::NAN).is_none());
    assert!(LoopGate::new(1.5, 4.0).is_err());
    assert!(LoopGate::new(0.99, -1.0).is_err());
}

#[test]
fn odometry_span_composes_the_steps_between_the_frames() {
    let steps: Vec<Pose> = (0..6)
        .map(|k| {
            se3::exp(&xi([
                0.1 * k as f64,
                0.0,
                1.0,
                0.01,
                0.05 * k as f64,
                -0.02,
            ]))
        })
        .collect();
    let covs: Vec<Matrix6<f64>> = (0..6)
        .map(|k| diag([1e-2, 2e-2, 3e-2, 1e-4, (k + 1) as f64 * 1e-4, 2e-4]))
        .collect();
    let (pose, cov) = odometry_between(&steps, &covs, 2, 5, &[]);
    let expected_pose = steps[2] * steps[3] * steps[4];
    assert!((pose.to_matrix() - expected_pose.to_matrix()).abs().max() < 1e-12);
    let c = compound(
        &compound(&covs[2], &covs[3], &steps[2], Order::Fourth),
        &covs[4],
        &(steps[2] * steps[3]),
        Order::Fourth,
    );
    assert!((cov - c).abs().max() < 1e-15);
    let (one, one_cov) = odometry_between(&steps, &covs, 4, 5, &[]);
    assert_eq!((one, one_cov), (steps[4], covs[4]));
}

#[test]
fn the_gate_passes_a_consistent_loop_and_rejects_an_inconsistent_one() {
    let gate = LoopGate::new(0.99, 4.0).unwrap();
    let truth = se3::exp(&xi([1.0, 0.1, -0.5, 0.02, 0.3, -0.01]));
    let loop_cov = diag([0.01, 0.01, 0.04, 1e-4, 1e-4, 1e-4]);
    let odo_cov = full_covariance();
    // Errors of about one standard deviation on each side.
    let e1 = xi([0.1, -0.1, 0.2, 0.01, -0.01, 0.01]);
    let e2 = xi([-0.1, 0.1, 0.2, -0.01, 0.015, 0.0]);
    let z = se3::exp(&e1) * truth;
    let o = se3::exp(&e2) * truth;
    let ok = gate.check(&z, &loop_cov, &o, &odo_cov);
    assert_eq!(ok.verdict, Verdict::Accepted, "{ok:?}");
    assert!(ok.mahalanobis_sq < 12.0 && ok.mahalanobis_sq > 0.0);
    // To first order the distance is that of e1 - e2 under the summed covariance.
    let d = e1 - e2;
    let expected = d.dot(&((loop_cov + odo_cov).try_inverse().unwrap() * d));
    assert!(
        (ok.mahalanobis_sq - expected).abs() < 0.05 * expected,
        "{} vs {expected}",
        ok.mahalanobis_sq
    );

    // 0.5 rad of yaw off, against standard deviations of 0.01 and ~0.02 rad.
    let wrong = se3::exp(&xi([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])) * truth;
    let bad = gate.check(&wrong, &loop_cov, &o, &odo_cov);
    assert_eq!(bad.verdict, Verdict::Inconsistent, "{bad:?}");
    assert!(bad.mahalanobis_sq > gate.threshold);
    // The same disagreement is accepted once the odometry is uncertain enough.
    let vague = gate.check(&wrong, &loop_cov, &o, &(odo_cov * 1e4));
    assert_eq!(vague.verdict, Verdict::Accepted, "{vague:?}");

    let far = se3::exp(&xi([5.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(
        gate.check(&far, &loop_cov, &far, &odo_cov).verdict,
        Verdict::TooFar
    );
    let mut broken = loop_cov;
    broken[(2, 2)] = f64::NAN;
    assert_eq!(
        gate.check(&z, &broken, &o, &odo_cov).verdict,
        Verdict::Unusable
    );
    assert_eq!(
        gate.check(&z, &-loop_cov, &o, &Matrix6::zeros()).verdict,
        Verdict::Unusable
    );
    assert!(gate.is_consistent(&ok) && !gate.is_consistent(&bad));

    // Without the consistency test (the paper's protocol) the same
    // disagreement is an edge, its distance still measured; the translation
    // and covariance checks stay.
    let open = gate.without_consistency();
    assert!(!open.consistency && gate.consistency);
    let taken = open.check(&wrong, &loop_cov, &o, &odo_cov);
    assert_eq!(taken.verdict, Verdict::Accepted, "{taken:?}");
    assert_eq!(taken.mahalanobis_sq, bad.mahalanobis_sq);
    assert!(!open.is_consistent(&taken));
    assert_eq!(
        open.check(&far, &loop_cov, &far, &odo_cov).verdict,
        Verdict::TooFar
    );
    assert_eq!(
        open.check(&z, &broken, &o, &odo_cov).verdict,
        Verdict::Unusable
    );
}

#[test]
fn edge_information_weighs_the_solver_residual_of_a_left_perturbation() {
    // Z = exp(eps^) T: the solver's residual log(Z^-1 T) must cost eps^T Sigma^-1 eps.
    let t = se3::exp(&xi([3.0, -1.0, 8.0, 0.2, -0.4, 0.3]));
    let sigma = full_covariance();
    let info = information_of(&t, &sigma).unwrap();
    for eps in [
        xi([1e-3, -2e-3, 5e-4, 1e-4, 2e-4, -3e-4]),
        xi([-4e-4, 1e-3, 2e-3, -2e-4, 1e-4, 5e-5]),
    ] {
        let z = se3::exp(&eps) * t;
        let e = se3::log(&(z.inverse() * t));
        let cost = e.dot(&(info * e));
        let expected = eps.dot(&(sigma.try_inverse().unwrap() * eps));
        assert!(
            (cost - expected).abs() < 1e-3 * expected,
            "{cost} vs {expected}"
        );
    }
    assert!(information_of(&t, &Matrix6::zeros()).is_none());
    let mean = fixed_covariance(&[
        diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        diag([3.0, 2.0, 1.0, 0.0, 1.0, 2.0]),
    ]);
    assert_eq!(mean, diag([2.0, 2.0, 2.0, 2.0, 3.0, 4.0]));
}

#[test]
fn loop_files_read_back_and_bad_lines_name_the_line() {
    let dir = std::env::temp_dir().join(format!("uvo-test-loop-file-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("00_loops.txt");
    let loops = vec![
        (
            LoopEdge {
                i: 3,
                j: 400,
                pose: se3::exp(&xi([0.5, 0.1, -1.0, 0.01, 0.2, 0.0])),
                covariance: full_covariance(),
            },
            2.5,
        ),
        (
            LoopEdge {
                i: 10,
                j: 720,
                pose: Pose::identity(),
                covariance: diag([1.0, 1.0, 1.0, 0.1, 0.1, 0.1]),
            },
            0.0,
        ),
    ];
    write_loops(&path, &loops).unwrap();
    let back = read_loops(&path).unwrap();
    assert_eq!(back.len(), 2);
    for ((a, da), (b, db)) in loops.iter().zip(&back) {
        assert_eq!((a.i, a.j), (b.i, b.j));
        assert!((a.pose.to_matrix() - b.pose.to_matrix()).abs().max() < 1e-9);
        assert!((a.covariance - b.covariance).abs().max() < 1e-9 * a.covariance.abs().max());
        assert!((da - db).abs() < 1e-6);
    }
    std::fs::write(
        &path,
        std::fs::read_to_string(&path).unwrap() + "5 4 1 2 3\n",
    )
    .unwrap();
    let e = format!("{:#}", read_loops(&path).unwrap_err());
    assert!(
        e.contains("00_loops.txt:4") && e.contains("expected 36 numbers"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two laps of a 40 m-radius circle (0.5 m a frame); the second lap revisits the first.
fn two_laps() -> Vec<Pose> {
    let per_lap = (std::f64::consts::TAU * 40.0 / 0.5).round() as usize;
    (0..2 * per_lap)
        .map(|k| {
            let a = k as f64 / per_lap as f64 * std::f64::consts::TAU;
            // KITTI camera: y down, driving along z, turning about y.
            let pos = Vector3::new(40.0 * (1.0 - a.cos()), 0.0, 40.0 * a.sin());
            Pose::new(uvo::lie::so3::exp(&Vector3::new(0.0, -a, 0.0)), pos)
        })
        .collect()
}

#[test]
fn exact_loop_edges_pull_a_drifting_odometry_back_to_the_truth() {
    let truth = two_laps();
    let per_lap = truth.len() / 2;
    let true_steps: Vec<Pose> = truth.windows(2).map(|w| w[0].inverse() * w[1]).collect();
    // Drift: every step yaws 0.2 mrad too far and drives 2% too long.
    let bias = se3::exp(&xi([0.0, 0.0, 0.0, 0.0, 2e-4, 0.0]));
    let steps: Vec<Pose> = true_steps
        .iter()
        .map(|s| Pose::new(s.r, s.t * 1.02) * bias)
        .collect();
    let step_cov = diag([1e-4, 1e-4, 1e-4, 1e-6, 1e-6, 1e-6]);
    let covs = vec![step_cov; steps.len()];
    let loops: Vec<LoopEdge> = (per_lap..truth.len())
        .step_by(25)
        .map(|j| {
            let i = j - per_lap;
            LoopEdge {
                i,
                j,
                pose: truth[i].inverse() * truth[j],
                covariance: step_cov * 0.1,
            }
        })
        .collect();
    let odometry = chain(&steps);
    let mut graph = build_graph(&steps, &covs, &loops, EdgeWeights::Network).unwrap();
    let report = optimize(&mut graph, &SolverOptions::default()).unwrap();
    assert!(
        report.converged && report.final_cost < report.initial_cost,
        "{report:?}"
    );
    let before = aligned_ate(&odometry, &truth).unwrap();
    let after = aligned_ate(&graph.poses, &truth).unwrap();
    eprintln!("ATE odometry {before:.3} m, loop-closed {after:.3} m");
    assert!(
        after < 0.5 * before,
        "ATE {after} not well below the odometry's {before}"
    );
    let row_before = score_row("no loops", &truth, &odometry).unwrap();
    let row_after = score_row("loops", &truth, &graph.poses).unwrap();
    assert!(
        row_after.unaligned_t_pct < row_before.unaligned_t_pct,
        "{row_after:?} vs {row_before:?}"
    );
    assert!(row_after.unaligned_r_deg_per_100m < row_before.unaligned_r_deg_per_100m);
    // Without loops the graph's optimum is the odometry itself.
    let mut plain = build_graph(&steps, &covs, &[], EdgeWeights::Network).unwrap();
    optimize(&mut plain, &SolverOptions::default()).unwrap();
    assert!(aligned_ate(&plain.poses, &odometry).unwrap() < 1e-9);
}
