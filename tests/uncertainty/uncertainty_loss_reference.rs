//! The f64 reference of the losses: its reverse-mode gradient against central
//! finite differences of its own forward, for random network outputs and
//! windows up to 5, for all four losses; the compounding backward alone; the
//! non-PD policy.

use nalgebra::{Matrix6, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uvo::lie::compound::{compound, Order};
use uvo::lie::{se3, Pose};
use uvo::reference::compound_backward::compound_backward;
use uvo::reference::losses::{self, LossConfig, LossKind};

fn random_spd(rng: &mut ChaCha8Rng, scale: f64) -> Matrix6<f64> {
    let m = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
    (m * m.transpose() + Matrix6::identity() * 0.1) * scale
}

fn random_batch(rng: &mut ChaCha8Rng, batch: usize, steps: usize) -> (Vec<f64>, Vec<f64>) {
    losses::random_inputs(rng, batch, steps)
}

#[test]
fn loss_gradient_matches_finite_differences_for_all_kinds() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (batch, steps) = (2, 6);
    for kind in [
        LossKind::Mse,
        LossKind::Nll,
        LossKind::MseComposed,
        LossKind::Uvo,
    ] {
        for window in [2, 3, 5] {
            let cfg = LossConfig::new(kind, window);
            let (out, gt) = random_batch(&mut rng, batch, steps);
            let res = losses::loss(&cfg, &out, &gt, batch, steps);
            assert!(res.loss.is_finite() && res.nonpd == 0);
            let h = 1e-6;
            let scale = res.grad.iter().fold(0.0f64, |a, g| a.max(g.abs()));
            let mut worst = 0.0f64;
            for p in 0..out.len() {
                let mut plus = out.clone();
                plus[p] += h;
                let mut minus = out.clone();
                minus[p] -= h;
                let fd = (losses::loss(&cfg, &plus, &gt, batch, steps).loss
                    - losses::loss(&cfg, &minus, &gt, batch, steps).loss)
                    / (2.0 * h);
                let err = (fd - res.grad[p]).abs() / scale;
                worst = worst.max(err);
                assert!(
                    err < 1e-6,
                    "{} W={window} param {p}: analytic {} vs fd {fd}",
                    kind.name(),
                    res.grad[p]
                );
            }
            println!("{:>12} W={window}: loss {:.6} (inc {:.6}, comp {:.6}), max |grad - fd| / max|grad| = {worst:.2e}", kind.name(), res.loss, res.l_inc, res.l_comp);
        }
    }
}

/// Standardised weights: a step's term is the sum of its squared per-axis
/// errors in units of the axis' spread (closed form), and the gradient
/// matches finite differences, for the incremental and the composed loss.
#[test]
fn standardised_weights_measure_each_axis_in_its_own_spread() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let std = [0.004, 0.0041, 0.354, 0.0008, 0.0104, 0.0012];
    let (out, gt) = random_batch(&mut rng, 1, 1);
    let cfg = LossConfig::standardised(LossKind::Mse, 2, &std);
    let e = Vector6::from_column_slice(&out[..6]) - se3::log(&losses::pose_from_row_major(&gt));
    let want: f64 = (0..6).map(|i| (e[i] / std[i]).powi(2)).sum();
    let got = losses::loss(&cfg, &out, &gt, 1, 1).loss;
    assert!(
        (got - want).abs() <= 1e-9 * want,
        "standardised mse {got} vs closed form {want}"
    );
    let deepvo: f64 = (0..6)
        .map(|i| {
            if i < 3 {
                e[i] * e[i]
            } else {
                100.0 * e[i] * e[i]
            }
        })
        .sum();
    assert!(
        (losses::loss(&LossConfig::new(LossKind::Mse, 2), &out, &gt, 1, 1).loss - deepvo).abs()
            <= 1e-12 * deepvo
    );

    let (batch, steps) = (2, 5);
    for kind in [LossKind::Mse, LossKind::MseComposed] {
        let cfg = LossConfig::standardised(kind, 3, &std);
        let (out, gt) = random_batch(&mut rng, batch, steps);
        let res = losses::loss(&cfg, &out, &gt, batch, steps);
        let scale = res.grad.iter().fold(0.0f64, |a, g| a.max(g.abs()));
        let h = 1e-7;
        for p in 0..out.len() {
            let (mut plus, mut minus) = (out.clone(), out.clone());
            plus[p] += h;
            minus[p] -= h;
            let fd = (losses::loss(&cfg, &plus, &gt, batch, steps).loss
                - losses::loss(&cfg, &minus, &gt, batch, steps).loss)
                / (2.0 * h);
            assert!(
                (fd - res.grad[p]).abs() / scale < 1e-6,
                "{} standardised param {p}: analytic {} vs fd {fd}",
                kind.name(),
                res.grad[p]
            );
        }
    }
}

#[test]
fn compound_backward_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let s1 = compound(
        &random_spd(&mut rng, 0.05),
        &random_spd(&mut rng, 0.05),
        &se3::exp(&Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0))),
        Order::Fourth,
    );
    let s2 = random_spd(&mut rng, 0.05);
    let t1 = se3::exp(&Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0)));
    let g = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let f = |a: &Matrix6<f64>, b: &Matrix6<f64>, t: &Pose| {
        (g.transpose() * compound(a, b, t, Order::Fourth)).trace()
    };
    let (g1, g2, gt) = compound_backward(&s1, &s2, &t1, &g, Order::Fourth);
    let h = 1e-6;
    for i in 0..6 {
        for j in 0..6 {
            let mut e = Matrix6::zeros();
            e[(i, j)] = h;
            let fd1 = (f(&(s1 + e), &s2, &t1) - f(&(s1 - e), &s2, &t1)) / (2.0 * h);
            let fd2 = (f(&s1, &(s2 + e), &t1) - f(&s1, &(s2 - e), &t1)) / (2.0 * h);
            assert!(
                (fd1 - g1[(i, j)]).abs() < 1e-7,
                "dSigma1[{i},{j}] {} vs {fd1}",
                g1[(i, j)]
            );
            assert!(
                (fd2 - g2[(i, j)]).abs() < 1e-7,
                "dSigma2[{i},{j}] {} vs {fd2}",
                g2[(i, j)]
            );
        }
        let mut d = Vector6::zeros();
        d[i] = h;
        let fdt =
            (f(&s1, &s2, &(se3::exp(&d) * t1)) - f(&s1, &s2, &(se3::exp(&-d) * t1))) / (2.0 * h);
        assert!((fdt - gt[i]).abs() < 1e-7, "dT[{i}] {} vs {fdt}", gt[i]);
    }
}

#[test]
fn windows_are_every_length_at_every_start() {
    assert_eq!(
        losses::windows(4, 5),
        vec![(0, 2), (1, 2), (2, 2), (0, 3), (1, 3), (0, 4)]
    );
    assert_eq!(losses::windows(1, 5), vec![]);
    assert_eq!(losses::windows(6, 2).len(), 5);
}

#[test]
fn incremental_nll_has_its_closed_form() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let (out, gt) = random_batch(&mut rng, 1, 1);
    let cfg = LossConfig::new(LossKind::Nll, 5);
    let res = losses::loss(&cfg, &out, &gt, 1, 1);
    let xi = Vector6::from_column_slice(&out[..6]);
    let s = Vector6::from_column_slice(&out[6..12]);
    let r = se3::log(&(se3::exp(&xi) * losses::pose_from_row_major(&gt).inverse()));
    let expect: f64 = (0..6).map(|i| r[i] * r[i] / s[i].exp() + s[i]).sum();
    assert!((res.loss - expect).abs() < 1e-12);
    assert_eq!(res.l_comp, 0.0);
    // uvo with one step has no window: equals nll.
    let uvo = losses::loss(&LossConfig::new(LossKind::Uvo, 5), &out, &gt, 1, 1);
    assert_eq!(uvo.loss, res.loss);
}

#[test]
fn a_non_pd_composed_covariance_is_counted_and_jittered_never_a_silent_nan() {
    // Huge rotation variances: the 4th-order terms make the composed matrix
    // indefinite.
    let mut found = false;
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    for _ in 0..200 {
        let (mut out, gt) = random_batch(&mut rng, 1, 3);
        for st in 0..3 {
            for c in 9..12 {
                out[st * 12 + c] = rng.random_range(1.0..3.0);
            }
        }
        let res = losses::loss(&LossConfig::new(LossKind::Uvo, 3), &out, &gt, 1, 3);
        if res.nonpd > 0 {
            found = true;
            assert_eq!(
                res.loss.is_nan(),
                res.failed > 0,
                "NaN exactly when a window failed"
            );
            assert!(res.grad.iter().all(|g| g.is_finite()));
        }
    }
    assert!(
        found,
        "no non-PD case produced; the test needs a harder input"
    );
}
