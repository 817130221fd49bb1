//! Target statistics for `standardised_targets`: the per-axis mean and
//! standard deviation of `xi_gt = log(T_gt)` over the training
//! distribution, which `uvo train` writes into `head.target_mean` /
//! `head.target_std` at the start of a fresh run (a resumed run keeps the
//! checkpoint's).
//!
//! "The training distribution" is what the sampler draws: every step of
//! every window, so a relative pose counts once per window that contains
//! it (steps near a sequence's ends fall in fewer windows), and each window
//! is played backwards with probability `reverse` (its poses inverted) and
//! mirrored with probability `mirror` (poses conjugated by diag(-1, 1, 1)),
//! independently, and takes every s-th frame with s uniform in
//! 1..=max_frame_skip. The statistics are the exact expectation over those
//! variants, not a sample of them, so they do not depend on the seed.
//!
//! The spread of an axis is the larger of two: the standard deviation of
//! `xi_gt`, and the RMS of that axis of the loss's residual
//! `log(exp(mean) T_gt^-1)` for the mean-step predictor. They differ where
//! the left residual mixes axes: lateral translation in the tangent barely
//! varies (std ~2e-4 m on the synthetic world) while a yaw error of the
//! forward step moves the residual's lateral part twenty times more; a
//! spread from `xi_gt` alone starts that axis's variance (`2 ln std`) so
//! small that its NLL term dominates the first hundreds of steps.

use crate::data::sampler::{mirror_pose, WindowSource};
use crate::lie::se3::{exp, log};
use crate::model::params::TARGET_STD_FLOOR;
use anyhow::{bail, Result};

/// `(mean, std)` per axis, translation first, then rotation (spec order);
/// each std at least [`TARGET_STD_FLOOR`].
pub fn target_statistics(
    source: &WindowSource,
    reverse: f64,
    mirror: f64,
) -> Result<([f64; 6], [f64; 6])> {
    let (reverse, mirror) = (reverse.clamp(0.0, 1.0), mirror.clamp(0.0, 1.0));
    let steps = source.config.seq_len;
    let skips = source.config.max_frame_skip.max(1);
    // coverage[s][k - 1][i]: windows of sequence s, drawn with skip k (each
    // skip with probability 1 / skips), holding the step from frame i to i + k.
    let mut coverage: Vec<Vec<Vec<f64>>> = source
        .sequences
        .iter()
        .map(|s| {
            (1..=skips)
                .map(|k| vec![0.0; s.poses.len().saturating_sub(k)])
                .collect()
        })
        .collect();
    let per_skip = 1.0 / skips as f64;
    for &(s, start) in &source.windows {
        for (k, cov) in (1..=skips).zip(&mut coverage[s as usize]) {
            for j in 0..steps {
                cov[start as usize + j * k] += per_skip;
            }
        }
    }
    let variants = [
        (false, false, (1.0 - reverse) * (1.0 - mirror)),
        (true, false, reverse * (1.0 - mirror)),
        (false, true, (1.0 - reverse) * mirror),
        (true, true, reverse * mirror),
    ];
    let (mut weight, mut sum, mut sum_sq) = (0.0, [0.0; 6], [0.0; 6]);
    let mut samples = Vec::new();
    let mut poses = Vec::new();
    for (seq, by_skip) in source.sequences.iter().zip(&coverage) {
        for (k, cov) in (1..=skips).zip(by_skip) {
            for (i, &count) in cov.iter().enumerate().filter(|(_, c)| **c > 0.0) {
                let t = seq.poses[i].inverse().compose(&seq.poses[i + k]);
                for &(rev, mir, p) in variants.iter().filter(|v| v.2 > 0.0) {
                    let t = if rev { t.inverse() } else { t };
                    let t = if mir { mirror_pose(&t) } else { t };
                    samples.push((log(&t), count * p));
                    poses.push((t, count * p));
                }
            }
        }
    }
    for (xi, w) in &samples {
        weight += w;
        for k in 0..6 {
            sum[k] += w * xi[k];
        }
    }
    if weight <= 0.0 {
        bail!("target statistics: the training sequences hold no window");
    }
    let mean = sum.map(|s| s / weight);
    // Deviations from the mean, not E[x^2] - mean^2: small spreads around a large mean survive.
    for (xi, w) in &samples {
        for k in 0..6 {
            sum_sq[k] += w * (xi[k] - mean[k]).powi(2);
        }
    }
    let mean_step = exp(&nalgebra::Vector6::from_column_slice(&mean));
    let mut residual_sq = [0.0; 6];
    for (t, w) in &poses {
        let r = log(&mean_step.compose(&t.inverse()));
        for k in 0..6 {
            residual_sq[k] += w * r[k].powi(2);
        }
    }
    let mut std = [0.0; 6];
    for k in 0..6 {
        std[k] = (sum_sq[k] / weight)
            .sqrt()
            .max((residual_sq[k] / weight).sqrt())
            .max(TARGET_STD_FLOOR);
    }
    if mean.iter().chain(&std).any(|v| !v.is_finite()) {
        bail!("target statistics are not finite (mean {mean:?}, std {std:?}): check the ground-truth poses");
    }
    Ok((mean, std))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::cache::FrameStack;
    use crate::data::sampler::{SamplerConfig, TrainSequence};
    use crate::lie::Pose;
    use nalgebra::Vector6;

    fn source(steps: &[Vector6<f64>], seq_len: usize) -> WindowSource {
        source_skipping(steps, seq_len, 1)
    }

    fn source_skipping(
        steps: &[Vector6<f64>],
        seq_len: usize,
        max_frame_skip: usize,
    ) -> WindowSource {
        let mut poses = vec![Pose::identity()];
        for xi in steps {
            let next = poses.last().expect("one").compose(&exp(xi));
            poses.push(next);
        }
        let frames = FrameStack {
            width: 2,
            height: 2,
            frames: poses.len(),
            rgb: vec![0; 12 * poses.len()],
        };
        let cfg = SamplerConfig {
            seq_len,
            batch: 1,
            max_frame_skip,
            ..SamplerConfig::default()
        };
        WindowSource::from_sequences(
            vec![TrainSequence {
                name: "t".into(),
                frames,
                poses,
            }],
            cfg,
        )
        .unwrap()
    }

    #[test]
    fn statistics_weight_steps_by_windows_and_follow_the_augmentation() {
        let a = Vector6::new(0.1, 0.0, 1.0, 0.01, 0.02, 0.0);
        let b = Vector6::new(-0.1, 0.2, 1.4, 0.0, -0.02, 0.03);
        // One window of two steps: each step counted once.
        let src = source(&[a, b], 2);
        let (mean, std) = target_statistics(&src, 0.0, 0.0).unwrap();
        let mean_step = exp(&Vector6::from_column_slice(&mean));
        for k in 0..6 {
            assert!((mean[k] - (a[k] + b[k]) / 2.0).abs() < 1e-12, "mean {k}");
            // The larger of the spread of xi and the RMS of the mean predictor's residual.
            let res = [a, b].map(|x| log(&mean_step.compose(&exp(&x).inverse()))[k]);
            let rms = ((res[0].powi(2) + res[1].powi(2)) / 2.0).sqrt();
            let want = ((a[k] - b[k]) / 2.0).abs().max(rms).max(TARGET_STD_FLOOR);
            assert!(
                (std[k] - want).abs() < 1e-12,
                "std {k}: {} vs {want}",
                std[k]
            );
            assert!(std[k] >= ((a[k] - b[k]) / 2.0).abs() - 1e-12);
        }
        // Three steps, windows of two: the middle step is in both windows.
        let src = source(&[a, b, a], 2);
        let (mean, _) = target_statistics(&src, 0.0, 0.0).unwrap();
        assert!((mean[2] - (1.0 + 2.0 * 1.4 + 1.0) / 4.0).abs() < 1e-12);
        // Mirroring half the windows centres x translation and y/z rotation.
        let (mean, std) = target_statistics(&source(&[a, b], 2), 0.0, 0.5).unwrap();
        for k in [0, 4, 5] {
            assert!(mean[k].abs() < 1e-12, "axis {k} mirrored: mean {}", mean[k]);
        }
        assert!((mean[2] - 1.2).abs() < 1e-12 && std[0] > 0.09);
        // Always reversed: every xi negated (log T^-1 = -log T).
        let (rev, _) = target_statistics(&source(&[a, b], 2), 1.0, 0.0).unwrap();
        assert!((rev[2] + 1.2).abs() < 1e-12);
    }

    #[test]
    fn statistics_count_every_skip_of_a_window_alike() {
        let a = Vector6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0);
        let b = Vector6::new(0.0, 0.0, 2.0, 0.0, 0.0, 0.0);
        // Three steps, windows of one step, skips 1 or 2: only start 0 leaves
        // room for a skip of 2 (frame 2 <= 3), start 1 too (frame 3).
        let src = source_skipping(&[a, b, a], 1, 2);
        assert_eq!(src.windows, vec![(0, 0), (0, 1)]);
        // Skip 1: steps a (1 m) and b (2 m); skip 2: a+b (3 m) and b+a (3 m).
        let (mean, _) = target_statistics(&src, 0.0, 0.0).unwrap();
        assert!(
            (mean[2] - (1.0 + 2.0 + 3.0 + 3.0) / 4.0).abs() < 1e-12,
            "{}",
            mean[2]
        );
    }
}
