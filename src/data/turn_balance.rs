//! Turn-balanced training windows: a window's draw weight grows as windows
//! that turn at its rate grow rare. A road world is mostly straight; sharp
//! corners are a few percent of the steps, and a network drawn uniformly
//! learns to make them too small (docs/LEARNING.md, "Why test is harder
//! than validation"). The weight is `share^-exponent`, where `share` is the
//! fraction of windows whose mean rotation per step falls in the window's
//! octave bin (0: uniform draws; 1: every occupied bin drawn equally often).

use crate::lie::{so3, Pose};

/// Upper edges of the turn-rate bins (deg per step); one more bin above.
const BIN_EDGES_DEG: [f64; 6] = [0.125, 0.25, 0.5, 1.0, 2.0, 4.0];

/// Mean rotation angle per step (deg) of the `steps` steps from `start`.
pub fn window_turn_rate(poses: &[Pose], start: usize, steps: usize) -> f64 {
    let total: f64 = (start..start + steps)
        .map(|k| so3::log(&(poses[k].inverse() * poses[k + 1]).r).norm())
        .sum();
    total.to_degrees() / steps.max(1) as f64
}

fn bin_of(rate_deg: f64) -> usize {
    BIN_EDGES_DEG
        .iter()
        .position(|&e| rate_deg < e)
        .unwrap_or(BIN_EDGES_DEG.len())
}

/// Each window's draw weight, `share of its bin ^ -exponent`.
pub fn balance_weights(turn_rates_deg: &[f64], exponent: f64) -> Vec<f64> {
    let mut counts = [0usize; BIN_EDGES_DEG.len() + 1];
    for &r in turn_rates_deg {
        counts[bin_of(r)] += 1;
    }
    let n = turn_rates_deg.len() as f64;
    turn_rates_deg
        .iter()
        .map(|&r| (counts[bin_of(r)] as f64 / n).powf(-exponent))
        .collect()
}

/// Draws indices in proportion to `weights` from their running sums.
pub struct WeightedDraw {
    cumulative: Vec<f64>,
}

impl WeightedDraw {
    pub fn new(weights: &[f64]) -> WeightedDraw {
        let mut sum = 0.0;
        let cumulative = weights
            .iter()
            .map(|w| {
                sum += w;
                sum
            })
            .collect();
        WeightedDraw { cumulative }
    }

    /// The index whose share of the total holds `u` in [0, 1).
    pub fn index(&self, u: f64) -> usize {
        let total = *self.cumulative.last().expect("at least one weight");
        let target = u * total;
        self.cumulative
            .partition_point(|&c| c <= target)
            .min(self.cumulative.len() - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lie::se3;
    use nalgebra::Vector6;

    /// How many windows fall in each bin, and the share of draws the weights
    /// give the bin: `(upper edge or None for the last, windows, draw share)`.
    fn bin_shares(turn_rates_deg: &[f64], weights: &[f64]) -> Vec<(Option<f64>, usize, f64)> {
        let total: f64 = weights.iter().sum();
        let mut out: Vec<(Option<f64>, usize, f64)> = (0..=BIN_EDGES_DEG.len())
            .map(|b| (BIN_EDGES_DEG.get(b).copied(), 0, 0.0))
            .collect();
        for (&r, &w) in turn_rates_deg.iter().zip(weights) {
            let b = &mut out[bin_of(r)];
            b.1 += 1;
            b.2 += w / total;
        }
        out
    }

    #[test]
    fn a_window_turning_one_degree_a_step_has_rate_one() {
        let step = se3::exp(&Vector6::new(0.0, 0.0, 1.0, 0.0, 1f64.to_radians(), 0.0));
        let mut poses = vec![Pose::identity()];
        for _ in 0..10 {
            let next = *poses.last().unwrap() * step;
            poses.push(next);
        }
        assert!((window_turn_rate(&poses, 2, 5) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn exponent_one_gives_every_occupied_bin_the_same_share() {
        // 90 straight windows, 9 bends, 1 corner.
        let mut rates = vec![0.01; 90];
        rates.extend([1.5; 9]);
        rates.push(3.0);
        let shares = bin_shares(&rates, &balance_weights(&rates, 1.0));
        let occupied: Vec<f64> = shares.iter().filter(|s| s.1 > 0).map(|s| s.2).collect();
        assert_eq!(occupied.len(), 3);
        for s in occupied {
            assert!((s - 1.0 / 3.0).abs() < 1e-12, "{shares:?}");
        }
        let uniform = bin_shares(&rates, &balance_weights(&rates, 0.0));
        assert!((uniform[bin_of(3.0)].2 - 0.01).abs() < 1e-12, "{uniform:?}");
    }

    #[test]
    fn the_weighted_draw_follows_the_weights() {
        let draw = WeightedDraw::new(&[1.0, 0.0, 3.0]);
        let mut hits = [0usize; 3];
        for k in 0..4000 {
            hits[draw.index((k as f64 + 0.5) / 4000.0)] += 1;
        }
        assert_eq!(hits, [1000, 0, 3000]);
    }
}
