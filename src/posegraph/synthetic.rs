//! Synthetic pose graphs with known ground truth, for tests and benchmarks:
//! a smooth 3D path, odometry edges between consecutive poses and loop edges
//! between poses that come back near each other, every measurement the true
//! relative pose perturbed by Gaussian noise of a known covariance.

use nalgebra::{Matrix6, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::graph::{Edge, PoseGraph};
use crate::lie::{se3, Pose};

#[derive(Clone, Copy, Debug)]
pub struct SyntheticSpec {
    pub poses: usize,
    /// Loop edges added between revisiting poses (at most this many).
    pub loops: usize,
    /// Standard deviation of the translation noise (per axis).
    pub sigma_translation: f64,
    /// Standard deviation of the rotation noise (rad, per axis).
    pub sigma_rotation: f64,
    pub seed: u64,
}

/// The true poses and a graph whose measurements are noisy and whose initial
/// poses chain the noisy odometry (as a front end would deliver them).
pub struct SyntheticGraph {
    pub truth: Vec<Pose>,
    pub graph: PoseGraph,
}

fn gaussian6(rng: &mut ChaCha8Rng, sigma_t: f64, sigma_r: f64) -> Vector6<f64> {
    let mut v = Vector6::zeros();
    for k in 0..6 {
        let z: f64 = StandardNormal.sample(rng);
        v[k] = z * if k < 3 { sigma_t } else { sigma_r };
    }
    v
}

/// A path on a few turns of a slowly rising helix, so that each turn passes
/// near the previous one (which is where the loop edges come from).
fn helix_path(n: usize) -> Vec<Pose> {
    let per_turn = 40.0;
    (0..n)
        .map(|k| {
            let a = k as f64 / per_turn * std::f64::consts::TAU;
            let pos = Vector3::new(10.0 * a.cos(), 10.0 * a.sin(), 0.05 * k as f64);
            // Heading along the tangent, with a small roll so all axes move.
            let phi = Vector3::new(0.1 * (0.3 * a).sin(), 0.0, a + std::f64::consts::FRAC_PI_2);
            Pose::new(crate::lie::so3::exp(&phi), pos)
        })
        .collect()
}

/// `spec.poses` must be at least 2.
pub fn synthetic_graph(spec: &SyntheticSpec) -> SyntheticGraph {
    assert!(
        spec.poses >= 2,
        "a synthetic graph needs at least two poses"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let truth = helix_path(spec.poses);
    let cov_diag = Vector6::new(
        spec.sigma_translation.powi(2),
        spec.sigma_translation.powi(2),
        spec.sigma_translation.powi(2),
        spec.sigma_rotation.powi(2),
        spec.sigma_rotation.powi(2),
        spec.sigma_rotation.powi(2),
    );
    let information = Matrix6::from_diagonal(&cov_diag.map(|v| 1.0 / v));
    let measure = |rng: &mut ChaCha8Rng, i: usize, j: usize| {
        let exact = truth[i].inverse() * truth[j];
        // The residual log(Z^-1 T_i^-1 T_j) at the truth is then exactly the noise.
        let noise = gaussian6(rng, spec.sigma_translation, spec.sigma_rotation);
        exact * se3::exp(&(-noise))
    };
    let mut edges = Vec::new();
    for k in 1..spec.poses {
        let z = measure(&mut rng, k - 1, k);
        edges.push(Edge {
            from: k - 1,
            to: k,
            measurement: z,
            information,
            line: 0,
        });
    }
    // Loop candidates: pose pairs one turn apart (within 3 m).
    let mut candidates = Vec::new();
    for j in 0..spec.poses {
        for i in 0..j.saturating_sub(20) {
            if (truth[i].t - truth[j].t).norm() < 3.0 {
                candidates.push((i, j));
            }
        }
    }
    for _ in 0..spec.loops.min(candidates.len()) {
        let pick = rng.random_range(0..candidates.len());
        let (i, j) = candidates.swap_remove(pick);
        let z = measure(&mut rng, i, j);
        edges.push(Edge {
            from: i,
            to: j,
            measurement: z,
            information,
            line: 0,
        });
    }
    let odometry: Vec<Pose> = edges[..spec.poses.saturating_sub(1)]
        .iter()
        .map(|e| e.measurement)
        .collect();
    let mut poses = crate::lie::pose_file::chain(&odometry);
    // Anchor the chain where the truth starts (vertex 0 is the fixed one).
    let start = truth[0];
    for p in poses.iter_mut() {
        *p = start * *p;
    }
    poses.truncate(spec.poses);
    let mut fixed = vec![false; spec.poses];
    fixed[0] = true;
    let graph = PoseGraph {
        ids: (0..spec.poses as i64).collect(),
        poses,
        fixed,
        edges,
    };
    SyntheticGraph { truth, graph }
}
