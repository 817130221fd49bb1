//! g2o files: exact read -> write -> read round trips, and the map from g2o's
//! error and information onto `[rho; phi]`.

use nalgebra::{Matrix6, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use uvo::lie::{se3, so3};
use uvo::posegraph::g2o::{format_g2o, parse_g2o, read_g2o, upper_triangle_index, write_g2o};
use uvo::posegraph::information::{
    g2o_information, g2o_information_matrix, numbers_from_pose, pose_from_numbers,
    tangent_information, upper_triangle,
};
use uvo::posegraph::synthetic::{synthetic_graph, SyntheticSpec};
use uvo::posegraph::{optimize, InfoConvention, PoseGraph, SolverOptions};

fn strip_lines(mut f: uvo::posegraph::g2o::G2oFile) -> uvo::posegraph::g2o::G2oFile {
    f.vertices.iter_mut().for_each(|v| v.line = 0);
    f.edges.iter_mut().for_each(|e| e.line = 0);
    f.fixed.iter_mut().for_each(|x| x.line = 0);
    f
}

#[test]
fn upper_triangle_index_walks_rows_of_the_upper_triangle() {
    let mut k = 0;
    for r in 0..6 {
        for c in r..6 {
            assert_eq!(upper_triangle_index(r, c), k);
            assert_eq!(upper_triangle_index(c, r), k);
            k += 1;
        }
    }
    assert_eq!(k, 21);
}

#[test]
fn round_trip_is_exact_on_a_real_file_and_on_a_solved_graph() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/posegraph/sphere2500.g2o");
    let a = read_g2o(&path).unwrap();
    assert_eq!((a.vertices.len(), a.edges.len()), (2500, 4949));
    let text = format_g2o(&a);
    let b = parse_g2o(&text, Path::new("written.g2o")).unwrap();
    assert_eq!(
        strip_lines(a.clone()),
        strip_lines(b.clone()),
        "records differ after a round trip"
    );
    assert_eq!(
        format_g2o(&b),
        text,
        "writing again must give the same text"
    );

    // A solved synthetic graph with FIX, non-diagonal information, odd numbers.
    let s = synthetic_graph(&SyntheticSpec {
        poses: 40,
        loops: 10,
        sigma_translation: 0.1,
        sigma_rotation: 0.02,
        seed: 1,
    });
    let mut graph = s.graph;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for e in graph.edges.iter_mut() {
        let a = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
        e.information = a * a.transpose() + Matrix6::identity() * 3.0;
    }
    optimize(&mut graph, &SolverOptions::default()).unwrap();
    let file = graph.to_new_g2o(InfoConvention::G2o);
    let dir = std::env::temp_dir().join(format!("uvo-posegraph-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("solved.g2o");
    write_g2o(&out, &file).unwrap();
    let back = read_g2o(&out).unwrap();
    assert_eq!(strip_lines(file.clone()), strip_lines(back.clone()));
    let again = PoseGraph::from_g2o(&back, &out, InfoConvention::G2o).unwrap();
    for (e, f) in graph.edges.iter().zip(&again.edges) {
        assert!((e.information - f.information).abs().max() < 1e-9 * e.information.abs().max());
    }
    assert_eq!(again.fixed, graph.fixed);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn quaternion_numbers_and_poses_convert_both_ways() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..50 {
        let xi = Vector6::from_fn(|_, _| rng.random_range(-3.0..3.0));
        let p = se3::exp(&xi);
        let n = numbers_from_pose(&p);
        assert!(n[6] >= 0.0);
        let q = pose_from_numbers(&n).unwrap();
        assert!((q.r - p.r).abs().max() < 1e-12 && (q.t - p.t).abs().max() < 1e-12);
    }
    // A quaternion of 90 degrees about z, scaled: g2o normalises it.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let p = pose_from_numbers(&[1.0, 2.0, 3.0, 0.0, 0.0, 2.0 * h, 2.0 * h]).unwrap();
    assert!(
        (so3::log(&p.r) - nalgebra::Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2)).norm()
            < 1e-12
    );
    assert!(pose_from_numbers(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).is_none());
}

/// g2o's error vector `[t(d); qv(d)]` of `d = exp(e^)`.
fn g2o_error(e: &Vector6<f64>) -> Vector6<f64> {
    let n = numbers_from_pose(&se3::exp(e));
    Vector6::new(n[0], n[1], n[2], n[3], n[4], n[5])
}

#[test]
fn g2o_convention_gives_g2os_cost_to_second_order() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let a = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let omega = a * a.transpose() + Matrix6::identity();
    let lambda = tangent_information(&omega, InfoConvention::G2o);
    for scale in [1e-2, 1e-3] {
        let e = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0)) * scale;
        let g = g2o_error(&e);
        let theirs = g.dot(&(omega * g));
        let ours = e.dot(&(lambda * e));
        // The forms agree up to third order in |e|.
        assert!(
            (theirs - ours).abs() < 10.0 * scale.powi(3) * omega.norm(),
            "scale {scale}: {theirs} vs {ours}"
        );
    }
    // GTSAM's reading differs by a factor 4 on a pure rotation.
    let rot = Vector6::new(0.0, 0.0, 0.0, 1e-4, 0.0, 0.0);
    let gtsam = tangent_information(&Matrix6::identity(), InfoConvention::Gtsam);
    let g2o = tangent_information(&Matrix6::identity(), InfoConvention::G2o);
    assert!((rot.dot(&(gtsam * rot)) / rot.dot(&(g2o * rot)) - 4.0).abs() < 1e-12);
    // The inverse map and the 21 numbers.
    for conv in [InfoConvention::G2o, InfoConvention::Gtsam] {
        let back = g2o_information(&tangent_information(&omega, conv), conv);
        assert!((back - omega).abs().max() < 1e-12);
    }
    assert_eq!(g2o_information_matrix(&upper_triangle(&omega)), omega);
}
