//! The pose-graph solver: Jacobians against finite differences, convergence on
//! synthetic graphs with known truth (exactly without noise, to the chi-square
//! level with noise), FIX, robust kernels against outlier loops, and the real
//! sphere2500 benchmark against GTSAM's optimum.

use nalgebra::{Matrix6, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use uvo::lie::{se3, Pose};
use uvo::posegraph::alignment::aligned_ate;
use uvo::posegraph::residual::{edge_residual, edge_residual_and_jacobians, retract};
use uvo::posegraph::robust::{RobustKernel, RobustKind};
use uvo::posegraph::synthetic::{synthetic_graph, SyntheticSpec};
use uvo::posegraph::{g2o, optimize, Edge, InfoConvention, PoseGraph, SolverOptions};

fn random_tangent(rng: &mut ChaCha8Rng, scale: f64) -> Vector6<f64> {
    Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0) * scale)
}

#[test]
fn edge_jacobians_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..20 {
        let ti = se3::exp(&random_tangent(&mut rng, 1.5));
        let tj = se3::exp(&random_tangent(&mut rng, 1.5));
        let z_inv = se3::exp(&random_tangent(&mut rng, 1.0));
        let (e, j_i, j_j) = edge_residual_and_jacobians(&ti, &tj, &z_inv);
        assert!((e - edge_residual(&ti, &tj, &z_inv)).norm() < 1e-12);
        let h = 1e-6;
        for k in 0..6 {
            let mut d = Vector6::zeros();
            d[k] = h;
            let fd_j = (edge_residual(&ti, &retract(&tj, &d), &z_inv)
                - edge_residual(&ti, &retract(&tj, &(-d)), &z_inv))
                / (2.0 * h);
            let fd_i = (edge_residual(&retract(&ti, &d), &tj, &z_inv)
                - edge_residual(&retract(&ti, &(-d)), &tj, &z_inv))
                / (2.0 * h);
            for r in 0..6 {
                assert!(
                    (fd_j[r] - j_j[(r, k)]).abs() < 1e-6,
                    "d e[{r}] / d delta_j[{k}]: fd {} vs {}",
                    fd_j[r],
                    j_j[(r, k)]
                );
                assert!(
                    (fd_i[r] - j_i[(r, k)]).abs() < 1e-6,
                    "d e[{r}] / d delta_i[{k}]: fd {} vs {}",
                    fd_i[r],
                    j_i[(r, k)]
                );
            }
        }
    }
}

fn max_pose_error(a: &[Pose], b: &[Pose]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| se3::log(&(x.inverse() * *y)).amax())
        .fold(0.0, f64::max)
}

#[test]
fn noise_free_graph_converges_to_the_truth_from_a_perturbed_start() {
    let spec = SyntheticSpec {
        poses: 150,
        loops: 60,
        sigma_translation: 0.05,
        sigma_rotation: 0.01,
        seed: 3,
    };
    let mut s = synthetic_graph(&spec);
    // Exact measurements, start far from the truth.
    for e in s.graph.edges.iter_mut() {
        e.measurement = s.truth[e.from].inverse() * s.truth[e.to];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (k, p) in s.graph.poses.iter_mut().enumerate() {
        *p = if k == 0 {
            s.truth[0]
        } else {
            se3::exp(&random_tangent(&mut rng, 0.3)) * s.truth[k]
        };
    }
    let before = max_pose_error(&s.graph.poses, &s.truth);
    let report = optimize(&mut s.graph, &SolverOptions::default()).unwrap();
    let after = max_pose_error(&s.graph.poses, &s.truth);
    assert!(before > 0.1, "start must be far from the truth ({before})");
    assert!(report.converged, "{:?}", report);
    assert!(after < 1e-8, "largest pose error after solving: {after}");
    assert!(
        report.final_cost < 1e-12 * report.initial_cost,
        "{:?}",
        report
    );
}

#[test]
fn noisy_graph_reaches_the_chi_square_level_and_beats_odometry() {
    let spec = SyntheticSpec {
        poses: 300,
        loops: 120,
        sigma_translation: 0.05,
        sigma_rotation: 0.01,
        seed: 5,
    };
    let mut s = synthetic_graph(&spec);
    let ate_before = aligned_ate(&s.graph.poses, &s.truth).unwrap();
    let fixed_pose = s.graph.poses[0];
    let report = optimize(&mut s.graph, &SolverOptions::default()).unwrap();
    let ate_after = aligned_ate(&s.graph.poses, &s.truth).unwrap();
    assert!(report.converged, "{:?}", report);
    assert_eq!(
        s.graph.poses[0], fixed_pose,
        "the fixed vertex must not move"
    );
    // At the optimum 2 F ~ chi-square with 6 (edges - free vertices) dof.
    let dof = 6.0 * (s.graph.edges.len() as f64 - (spec.poses as f64 - 1.0));
    let two_f = 2.0 * report.final_cost;
    assert!(
        (two_f - dof).abs() < 5.0 * (2.0 * dof).sqrt(),
        "2F = {two_f}, dof = {dof}"
    );
    assert!(
        ate_after < ate_before / 5.0,
        "ATE {ate_before} -> {ate_after}"
    );
    assert!(
        ate_after < 0.2,
        "ATE after solving {ate_after} m with 5 cm noise"
    );
}

#[test]
fn fix_records_choose_the_gauge() {
    let spec = SyntheticSpec {
        poses: 60,
        loops: 20,
        sigma_translation: 0.05,
        sigma_rotation: 0.01,
        seed: 9,
    };
    let s = synthetic_graph(&spec);
    let mut file = s.graph.to_new_g2o(InfoConvention::G2o);
    file.fixed = vec![g2o::FixRecord { id: 30, line: 0 }];
    let mut graph = PoseGraph::from_g2o(&file, Path::new("mem.g2o"), InfoConvention::G2o).unwrap();
    assert!(graph.fixed[30] && !graph.fixed[0]);
    let p30 = graph.poses[30];
    let p0 = graph.poses[0];
    optimize(&mut graph, &SolverOptions::default()).unwrap();
    assert_eq!(graph.poses[30], p30);
    assert!(
        max_pose_error(&[graph.poses[0]], &[p0]) > 1e-6,
        "vertex 0 is free and must move"
    );
}

#[test]
fn robust_kernels_match_their_derivative_and_reject_outlier_loops() {
    for kind in [RobustKind::Huber, RobustKind::Cauchy] {
        let k = RobustKernel::new(kind, 2.0);
        for &s in &[0.5, 3.9, 4.1, 10.0, 400.0] {
            let h = 1e-6 * s;
            let fd = (k.rho(s + h) - k.rho(s - h)) / (2.0 * h);
            assert!(
                (fd - k.weight(s)).abs() < 1e-6,
                "{kind:?} at s={s}: rho' {fd} vs weight {}",
                k.weight(s)
            );
            assert!(k.rho(s) <= s + 1e-12);
        }
    }
    let spec = SyntheticSpec {
        poses: 200,
        loops: 80,
        sigma_translation: 0.05,
        sigma_rotation: 0.01,
        seed: 21,
    };
    let clean = synthetic_graph(&spec);
    let mut with_outliers = clean.graph.clone();
    // Ten false loop closures: far-apart poses claimed to be 1 m apart.
    let info = with_outliers.edges[0].information;
    for k in 0..10 {
        let (i, j) = (5 + 17 * k, 100 + 9 * k);
        let z = se3::exp(&Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.3));
        with_outliers.edges.push(Edge {
            from: i,
            to: j,
            measurement: z,
            information: info,
            line: 0,
        });
    }
    let solve = |mut g: PoseGraph, kind| {
        let opts = SolverOptions {
            robust: RobustKernel::new(kind, uvo::posegraph::robust::DEFAULT_WIDTH),
            ..Default::default()
        };
        optimize(&mut g, &opts).unwrap();
        aligned_ate(&g.poses, &clean.truth).unwrap()
    };
    let reference = solve(clean.graph.clone(), RobustKind::None);
    let plain = solve(with_outliers.clone(), RobustKind::None);
    let cauchy = solve(with_outliers.clone(), RobustKind::Cauchy);
    let huber = solve(with_outliers, RobustKind::Huber);
    assert!(
        plain > 5.0 * reference,
        "outliers must hurt least squares: {plain} vs clean {reference}"
    );
    assert!(
        cauchy < 1.5 * reference,
        "Cauchy must ignore the outliers: {cauchy} vs clean {reference}"
    );
    assert!(
        huber < plain,
        "Huber must do better than least squares: {huber} vs {plain}"
    );
}

#[test]
fn information_matrix_is_used_as_a_weight() {
    // Two contradicting measurements of one edge: the solution is their
    // information-weighted mean (exact for pure translations).
    let w1 = 4.0;
    let w2 = 1.0;
    let z1 = se3::exp(&Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    let z2 = se3::exp(&Vector6::new(2.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    let mut g = PoseGraph {
        ids: vec![0, 1],
        poses: vec![Pose::identity(), Pose::identity()],
        fixed: vec![true, false],
        edges: vec![
            Edge {
                from: 0,
                to: 1,
                measurement: z1,
                information: Matrix6::identity() * w1,
                line: 0,
            },
            Edge {
                from: 0,
                to: 1,
                measurement: z2,
                information: Matrix6::identity() * w2,
                line: 0,
            },
        ],
    };
    optimize(&mut g, &SolverOptions::default()).unwrap();
    let expected = (w1 * 1.0 + w2 * 2.0) / (w1 + w2);
    assert!(
        (g.poses[1].t.x - expected).abs() < 1e-9,
        "{} vs {expected}",
        g.poses[1].t.x
    );
    assert!(g.poses[1].t.y.abs() < 1e-12 && g.poses[1].t.z.abs() < 1e-12);
}

/// GTSAM 4.3.0's LevenbergMarquardtOptimizer reaches error 364.4948685 on this
/// file (readG2o; tools/gtsam_sphere2500.py prints it); with GTSAM's reading of
/// the information the two tools minimise the same cost.
const GTSAM_SPHERE2500_FINAL_ERROR: f64 = 364.494_868_5;

#[test]
fn sphere2500_reaches_gtsams_optimum() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/posegraph");
    let path = dir.join("sphere2500.g2o");
    let file = g2o::read_g2o(&path).unwrap();
    let mut graph = PoseGraph::from_g2o(&file, &path, InfoConvention::Gtsam).unwrap();
    let truth = uvo::lie::pose_file::read_poses(&dir.join("sphere2500_gt.txt")).unwrap();
    let report = optimize(&mut graph, &SolverOptions::default()).unwrap();
    assert!(report.converged, "{:?}", report);
    let rel = (report.final_cost - GTSAM_SPHERE2500_FINAL_ERROR) / GTSAM_SPHERE2500_FINAL_ERROR;
    assert!(
        rel < 1e-7,
        "final cost {} vs GTSAM {}",
        report.final_cost,
        GTSAM_SPHERE2500_FINAL_ERROR
    );
    let ate = aligned_ate(&graph.poses, &truth).unwrap();
    assert!(ate < 0.21, "ATE {ate}");
}

#[test]
fn sparse_gauss_newton_step_matches_a_dense_one_from_finite_differences() {
    use uvo::posegraph::normal_equations::NormalEquations;
    use uvo::posegraph::solver::linearize;
    let spec = SyntheticSpec {
        poses: 45,
        loops: 15,
        sigma_translation: 0.2,
        sigma_rotation: 0.05,
        seed: 13,
    };
    let mut s = synthetic_graph(&spec);
    s.graph.fixed[7] = true; // a second fixed vertex inside the chain
    let g = &s.graph;
    let z_inv: Vec<Pose> = g.edges.iter().map(|e| e.measurement.inverse()).collect();
    let mut system = NormalEquations::new(g).unwrap();
    linearize(g, &z_inv, &RobustKernel::default(), &mut system);
    let sparse = system.solve_damped(&vec![0.0; system.dim()]).unwrap();

    // Dense: stack whitened residuals, Jacobian by central differences of retractions.
    let free: Vec<usize> = (0..g.poses.len()).filter(|&k| !g.fixed[k]).collect();
    let n = 6 * free.len();
    let m = 6 * g.edges.len();
    let whiten: Vec<Matrix6<f64>> = g
        .edges
        .iter()
        .map(|e| e.information.cholesky().unwrap().l().transpose())
        .collect();
    let residuals = |poses: &[Pose]| {
        let mut r = nalgebra::DVector::zeros(m);
        for (k, e) in g.edges.iter().enumerate() {
            let v = whiten[k] * edge_residual(&poses[e.from], &poses[e.to], &z_inv[k]);
            r.rows_mut(6 * k, 6).copy_from(&v);
        }
        r
    };
    let mut jac = nalgebra::DMatrix::zeros(m, n);
    let h = 1e-6;
    for (c, &v) in free.iter().enumerate() {
        for k in 0..6 {
            let mut d = Vector6::zeros();
            d[k] = h;
            let mut plus = g.poses.clone();
            plus[v] = retract(&g.poses[v], &d);
            let mut minus = g.poses.clone();
            minus[v] = retract(&g.poses[v], &(-d));
            jac.set_column(
                6 * c + k,
                &((residuals(&plus) - residuals(&minus)) / (2.0 * h)),
            );
        }
    }
    let r0 = residuals(&g.poses);
    let hess = jac.transpose() * &jac;
    let dense = hess.cholesky().unwrap().solve(&(-(jac.transpose() * r0)));
    let scale = dense.amax();
    for i in 0..n {
        assert!(
            (dense[i] - sparse[i]).abs() < 1e-5 * scale,
            "unknown {i}: dense {} vs sparse {}",
            dense[i],
            sparse[i]
        );
    }
}
