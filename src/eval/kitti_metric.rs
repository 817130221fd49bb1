//! The KITTI odometry benchmark metric, computed the way its development kit
//! computes it (`shared/spec/uvo-math.md`, "Evaluation").
//!
//! Segment choice is discrete, so it is the part that must match the devkit
//! bit for bit: the devkit keeps path distances in 32-bit floats and compares
//! `dist[j] > dist[first] + len` in floats, and so do we. The errors of a
//! segment are then computed in f64 (the devkit's matrices are doubles too).

use crate::lie::Pose;
use serde::Serialize;

/// Segment lengths of the benchmark (m).
pub const SEGMENT_LENGTHS_M: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];

/// A segment may start at every `STEP_FRAMES`-th frame.
pub const STEP_FRAMES: usize = 10;

/// One evaluated segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentError {
    pub first_frame: usize,
    pub last_frame: usize,
    pub length_m: f64,
    /// Rotation error per metre (rad/m).
    pub r_err: f64,
    /// Translation error per metre (m/m).
    pub t_err: f64,
}

/// Mean errors over a set of segments, in the benchmark's units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MeanError {
    pub segments: usize,
    pub t_rel_pct: f64,
    pub r_deg_per_100m: f64,
}

/// The same for one segment length.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LengthError {
    /// Whole metres (the benchmark's lengths are), so the JSON reads `100`.
    pub length_m: u32,
    pub segments: usize,
    pub t_rel_pct: f64,
    pub r_deg_per_100m: f64,
}

/// Cumulative path length of a trajectory, frame by frame, as the devkit
/// keeps it (f32, each step added in f64 then rounded).
pub fn trajectory_distances(poses: &[Pose]) -> Vec<f32> {
    let mut dist = Vec::with_capacity(poses.len());
    if poses.is_empty() {
        return dist;
    }
    dist.push(0.0f32);
    for w in poses.windows(2) {
        let step = (w[1].t - w[0].t).norm();
        let prev = *dist.last().expect("non-empty");
        dist.push((prev as f64 + step) as f32);
    }
    dist
}

/// The first frame after `first` whose distance exceeds `dist[first] + len`.
pub fn last_frame_of_segment(dist: &[f32], first: usize, len: f64) -> Option<usize> {
    let target = dist[first] + len as f32;
    (first..dist.len()).find(|&j| dist[j] > target)
}

/// Rotation angle of an error pose as the devkit clamps it (rad).
pub fn rotation_error(e: &Pose) -> f64 {
    let d = 0.5 * (e.r.trace() - 1.0);
    d.clamp(-1.0, 1.0).acos()
}

pub fn translation_error(e: &Pose) -> f64 {
    e.t.norm()
}

/// Every segment of one sequence. Distances come from the GROUND TRUTH.
/// `gt` and `est` must have the same length (checked by the caller).
pub fn sequence_errors(gt: &[Pose], est: &[Pose]) -> Vec<SegmentError> {
    assert_eq!(
        gt.len(),
        est.len(),
        "pose counts are checked when the files are read"
    );
    let dist = trajectory_distances(gt);
    let mut out = Vec::new();
    for first in (0..gt.len()).step_by(STEP_FRAMES) {
        for &len in SEGMENT_LENGTHS_M.iter() {
            let Some(last) = last_frame_of_segment(&dist, first, len) else {
                continue;
            };
            let delta_gt = gt[first].inverse() * gt[last];
            let delta_est = est[first].inverse() * est[last];
            let error = delta_est.inverse() * delta_gt;
            out.push(SegmentError {
                first_frame: first,
                last_frame: last,
                length_m: len,
                r_err: rotation_error(&error) / len,
                t_err: translation_error(&error) / len,
            });
        }
    }
    out
}

/// Mean of a set of segments in % and deg/100 m (zeros for no segment).
pub fn mean_error<'a>(segments: impl IntoIterator<Item = &'a SegmentError>) -> MeanError {
    let (mut n, mut t, mut r) = (0usize, 0.0f64, 0.0f64);
    for s in segments {
        n += 1;
        t += s.t_err;
        r += s.r_err;
    }
    let (t_mean, r_mean) = if n == 0 {
        (0.0, 0.0)
    } else {
        (t / n as f64, r / n as f64)
    };
    MeanError {
        segments: n,
        t_rel_pct: 100.0 * t_mean,
        r_deg_per_100m: r_mean.to_degrees() * 100.0,
    }
}

/// Mean errors per segment length (lengths with no segment are listed with 0 segments).
pub fn per_length_errors(segments: &[SegmentError]) -> Vec<LengthError> {
    SEGMENT_LENGTHS_M
        .iter()
        .map(|&len| {
            let m = mean_error(segments.iter().filter(|s| s.length_m == len));
            LengthError {
                length_m: len as u32,
                segments: m.segments,
                t_rel_pct: m.t_rel_pct,
                r_deg_per_100m: m.r_deg_per_100m,
            }
        })
        .collect()
}
