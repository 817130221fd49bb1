//! How predicted steps follow the true ones, per tangent axis `[rho; phi]`:
//! Pearson's correlation (do they move together) and the gain, the
//! least-squares slope of the predicted on the true step (do they move as
//! far). A network that under-turns has a yaw correlation near 1 and a yaw
//! gain well under 1: its turns are right in direction and too small, which
//! the rotation drift shows and the correlation does not.

use super::correlation::{centred_sums, pearson};
use crate::lie::{se3, Pose};
use nalgebra::Vector6;

/// Slope of the least-squares line `predicted ~ a + gain * truth`; None when
/// `truth` is constant (or shorter than two).
pub fn gain(predicted: &[f64], truth: &[f64]) -> Option<f64> {
    let (spt, _, stt) = centred_sums(predicted, truth)?;
    (stt > 0.0).then(|| spt / stt)
}

/// Per axis, the correlation and gain of predicted steps against true ones.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepAgreement {
    pub correlation: [Option<f64>; 6],
    pub gain: [Option<f64>; 6],
}

/// Collects step pairs, as tangents (`se3::log`), and scores them.
#[derive(Default)]
pub struct StepPairs {
    predicted: Vec<Vector6<f64>>,
    truth: Vec<Vector6<f64>>,
}

impl StepPairs {
    pub fn push(&mut self, predicted: &Pose, truth: &Pose) {
        self.predicted.push(se3::log(predicted));
        self.truth.push(se3::log(truth));
    }

    pub fn agreement(&self) -> StepAgreement {
        let axis = |v: &[Vector6<f64>], k: usize| v.iter().map(|l| l[k]).collect::<Vec<_>>();
        let per_axis = |f: fn(&[f64], &[f64]) -> Option<f64>| {
            std::array::from_fn(|k| f(&axis(&self.predicted, k), &axis(&self.truth, k)))
        };
        StepAgreement {
            correlation: per_axis(pearson),
            gain: per_axis(gain),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gain_is_the_slope_whatever_the_offset_and_none_for_constant_truth() {
        let truth = [0.3, -1.2, 2.5, 0.0, 0.7];
        let under: Vec<f64> = truth.iter().map(|t| 0.4 * t + 0.1).collect();
        assert!((gain(&under, &truth).unwrap() - 0.4).abs() < 1e-12);
        assert!((pearson(&under, &truth).unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(gain(&under, &[2.0; 5]), None);
        assert_eq!(gain(&[1.0], &[2.0]), None);
    }

    #[test]
    fn an_under_turning_estimate_keeps_its_correlation_and_loses_gain() {
        let mut pairs = StepPairs::default();
        for k in 0..20 {
            let yaw = 0.02 * (k as f64 - 9.5);
            let truth = se3::exp(&Vector6::new(
                0.0,
                0.0,
                1.0 + 0.01 * k as f64,
                0.0,
                yaw,
                0.0,
            ));
            let predicted = se3::exp(&Vector6::new(
                0.0,
                0.0,
                1.0 + 0.01 * k as f64,
                0.0,
                0.5 * yaw,
                0.0,
            ));
            pairs.push(&predicted, &truth);
        }
        let a = pairs.agreement();
        assert!((a.correlation[4].unwrap() - 1.0).abs() < 1e-6, "{a:?}");
        assert!((a.gain[4].unwrap() - 0.5).abs() < 0.01, "{a:?}");
        assert!((a.gain[2].unwrap() - 1.0).abs() < 0.01, "{a:?}");
    }
}
