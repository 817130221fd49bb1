//! The KITTI metric: the published ORB-SLAM2 figures on sequence 00, zeros for
//! a trajectory against itself, and a synthetic drift computed by hand.

use nalgebra::{Matrix3, Vector3};
use std::path::PathBuf;
use uvo::eval::kitti_metric::{
    last_frame_of_segment, mean_error, per_length_errors, sequence_errors, trajectory_distances,
    SEGMENT_LENGTHS_M,
};
use uvo::lie::{pose_file::read_poses, so3, Pose};

fn kitti00(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/kitti00")
        .join(name)
}

/// Rounds as the benchmark prints its table (two decimals).
fn printed(v: f64) -> String {
    format!("{v:.2}")
}

#[test]
fn orbslam2_stereo_on_00_gives_the_published_figures() {
    let gt = read_poses(&kitti00("00_gt.txt")).unwrap();
    let est = read_poses(&kitti00("00_orbslam2_stereo.txt")).unwrap();
    let segments = sequence_errors(&gt, &est);
    let m = mean_error(&segments);
    assert_eq!(printed(m.t_rel_pct), "0.70", "t_rel = {}", m.t_rel_pct);
    assert_eq!(
        printed(m.r_deg_per_100m),
        "0.25",
        "r_rel = {}",
        m.r_deg_per_100m
    );
    // The segment count issue 6 quotes for sequence 00.
    assert_eq!(m.segments, 3283);
    // Every start is a multiple of 10 and every length is tried.
    assert!(segments.iter().all(|s| s.first_frame % 10 == 0));
    let per = per_length_errors(&segments);
    assert_eq!(per.len(), 8);
    assert_eq!(per.iter().map(|l| l.segments).sum::<usize>(), m.segments);
    assert!(per.iter().all(|l| l.segments > 0));
}

/// The nearest rotation (SVD): the files print 7 digits, so their rotation
/// blocks are orthonormal only to ~1e-7.
fn orthonormalised(poses: &[Pose]) -> Vec<Pose> {
    poses
        .iter()
        .map(|p| {
            let svd = p.r.svd(true, true);
            Pose::new(svd.u.unwrap() * svd.v_t.unwrap(), p.t)
        })
        .collect()
}

#[test]
fn a_trajectory_against_itself_gives_zeros() {
    let gt = orthonormalised(&read_poses(&kitti00("00_gt.txt")).unwrap());
    let m = mean_error(&sequence_errors(&gt, &gt));
    assert!(m.segments > 0);
    assert!(m.t_rel_pct.abs() < 1e-9, "{}", m.t_rel_pct);
    // acos of (tr - 1) / 2 at 1 - 1e-16 is ~1e-8 rad: zero to far below the printed digits.
    assert!(m.r_deg_per_100m.abs() < 1e-5, "{}", m.r_deg_per_100m);
    assert_eq!(printed(m.r_deg_per_100m), "0.00");
}

#[test]
fn the_raw_file_against_itself_shows_only_its_rounding() {
    // The devkit's acos reads the file's 7-digit rounding of R as a rotation
    // of ~sqrt(1e-7) rad; the translation part is exactly zero.
    let gt = read_poses(&kitti00("00_gt.txt")).unwrap();
    let m = mean_error(&sequence_errors(&gt, &gt));
    assert!(m.t_rel_pct.abs() < 1e-9, "{}", m.t_rel_pct);
    assert!(m.r_deg_per_100m < 0.01, "{}", m.r_deg_per_100m);
    assert_eq!(printed(m.r_deg_per_100m), "0.01");
}

/// Straight line along z, 1 m per frame.
fn straight_line(frames: usize) -> Vec<Pose> {
    (0..frames)
        .map(|i| Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, i as f64)))
        .collect()
}

#[test]
fn segment_ends_at_the_first_frame_beyond_its_length() {
    let gt = straight_line(1000);
    let dist = trajectory_distances(&gt);
    assert_eq!(dist[999], 999.0);
    // dist[j] > dist[first] + len: strictly beyond, so 100 m from frame 0 ends at 101.
    assert_eq!(last_frame_of_segment(&dist, 0, 100.0), Some(101));
    assert_eq!(last_frame_of_segment(&dist, 900, 100.0), None);
    let segments = sequence_errors(&gt, &gt);
    // Starts 0, 10, ..., 990; a length L fits when first + L + 1 <= 999.
    let expected: usize = SEGMENT_LENGTHS_M
        .iter()
        .map(|&l| {
            (0..1000)
                .step_by(10)
                .filter(|&f| f + (l as usize) < 999)
                .count()
        })
        .sum();
    assert_eq!(segments.len(), expected);
}

#[test]
fn a_known_scale_drift_gives_the_value_computed_by_hand() {
    // The estimate travels 1 % too far: over a segment of L m (which spans
    // L + 1 frames of 1 m here) the error is 0.01 (L + 1) m, so
    // t_err = 0.01 (L + 1) / L; no rotation error.
    let gt = straight_line(1000);
    let est: Vec<Pose> = gt.iter().map(|p| Pose::new(p.r, p.t * 1.01)).collect();
    let segments = sequence_errors(&gt, &est);
    for s in &segments {
        let hand = 0.01 * (s.length_m + 1.0) / s.length_m;
        assert!((s.t_err - hand).abs() < 1e-12, "{} vs {}", s.t_err, hand);
        assert_eq!(s.r_err, 0.0);
    }
    let m = mean_error(&segments);
    let hand: f64 = segments
        .iter()
        .map(|s| 0.01 * (s.length_m + 1.0) / s.length_m)
        .sum::<f64>()
        / segments.len() as f64;
    assert!((m.t_rel_pct - 100.0 * hand).abs() < 1e-10);
}

#[test]
fn a_known_heading_drift_gives_the_value_computed_by_hand() {
    // Ground truth straight; the estimate yaws by a constant 0.001 rad per
    // frame. Over a segment of n = L + 1 frames the relative rotation error
    // is n * 0.001 rad whatever the start, so r_err = 0.001 (L + 1) / L.
    let gt = straight_line(1000);
    let step = Pose::new(
        so3::exp(&Vector3::new(0.0, 0.001, 0.0)),
        Vector3::new(0.0, 0.0, 1.0),
    );
    let mut est = vec![Pose::identity()];
    for _ in 1..1000 {
        let next = est.last().unwrap() * &step;
        est.push(next);
    }
    let segments = sequence_errors(&gt, &est);
    assert!(!segments.is_empty());
    for s in &segments {
        let hand = 0.001 * (s.length_m + 1.0) / s.length_m;
        assert!((s.r_err - hand).abs() < 1e-9, "{} vs {}", s.r_err, hand);
    }
}
