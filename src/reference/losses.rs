//! f64 oracle of the four training losses (`mse`, `nll`, `mse-composed`,
//! `uvo`) and their reverse-mode gradient with respect to the network's raw
//! outputs `[xi (6), s (6)]` per step. The GPU kernels (`shaders/uvo_loss.wgsl`)
//! follow this code step for step: same window order, same non-PD policy.
//! Formulas: `shared/spec/uvo-math.md`, "The loss" and "Baseline losses".

use super::cholesky;
use super::compound_backward::compound_backward;
use crate::lie::compound::{compound, Order};
use crate::lie::{se3, Pose};
use nalgebra::{Matrix6, Vector6};

pub use crate::ops::loss_config::{windows, LossConfig, LossKind, DEEPVO_ROTATION_WEIGHT};

/// Loss value, parts, non-PD counts and the gradient `[B, L, 12]`.
#[derive(Clone, Debug)]
pub struct LossResult {
    pub loss: f64,
    pub l_inc: f64,
    pub l_comp: f64,
    /// Composed covariances that needed jitter (failed ones included).
    pub nonpd: u32,
    /// Composed covariances not PD even with the largest jitter (their term
    /// is NaN and contributes no gradient).
    pub failed: u32,
    pub grad: Vec<f64>,
}

/// One step of the network output.
#[derive(Clone, Copy, Debug)]
pub struct Step {
    pub xi: Vector6<f64>,
    pub s: Vector6<f64>,
}

impl Step {
    pub fn from_slice(v: &[f64]) -> Step {
        Step {
            xi: Vector6::from_column_slice(&v[0..6]),
            s: Vector6::from_column_slice(&v[6..12]),
        }
    }
}

/// A 4x4 row-major ground-truth relative pose.
pub fn pose_from_row_major(v: &[f64]) -> Pose {
    Pose::from_row_major(v)
}

/// Value and gradient (per step: 12 numbers) of one term.
pub struct Term {
    pub value: f64,
    pub grad: Vec<[f64; 12]>,
    pub nonpd: bool,
    pub failed: bool,
}

fn weighted_square(e: &Vector6<f64>, w: &[f64; 6]) -> (f64, Vector6<f64>) {
    let v = (0..6).map(|i| w[i] * e[i] * e[i]).sum();
    (v, Vector6::from_fn(|i, _| 2.0 * w[i] * e[i]))
}

fn pack(g_xi: &Vector6<f64>, g_s: &Vector6<f64>) -> [f64; 12] {
    let mut out = [0.0; 12];
    out[..6].copy_from_slice(g_xi.as_slice());
    out[6..].copy_from_slice(g_s.as_slice());
    out
}

/// The per-step term of step `step` (the incremental part).
pub fn step_term(cfg: &LossConfig, step: &Step, gt: &Pose) -> Term {
    if cfg.kind.is_nll() {
        // Sigma = diag(exp s): r^T Sigma^-1 r + sum s.
        let that = se3::exp(&step.xi);
        let r = se3::log(&(that * gt.inverse()));
        let inv_var = step.s.map(|s| (-s).exp());
        let value = (0..6).map(|i| r[i] * r[i] * inv_var[i] + step.s[i]).sum();
        let g_r = r.component_mul(&inv_var) * 2.0;
        let g_s = Vector6::from_fn(|i, _| 1.0 - r[i] * r[i] * inv_var[i]);
        let g_that = se3::left_jacobian_inv(&r).transpose() * g_r;
        let g_xi = se3::left_jacobian(&step.xi).transpose() * g_that;
        Term {
            value,
            grad: vec![pack(&g_xi, &g_s)],
            nonpd: false,
            failed: false,
        }
    } else {
        let e = step.xi - se3::log(gt);
        let (value, g_xi) = weighted_square(&e, &cfg.axis_weights);
        Term {
            value,
            grad: vec![pack(&g_xi, &Vector6::zeros())],
            nonpd: false,
            failed: false,
        }
    }
}

/// The composed term of the window `steps` (length >= 2) against the ground
/// truth of the same steps. Poses and covariances are folded left to right;
/// the backward walks the fold in reverse.
pub fn window_term(cfg: &LossConfig, steps: &[Step], gts: &[Pose]) -> Term {
    let w = steps.len();
    let poses: Vec<Pose> = steps.iter().map(|s| se3::exp(&s.xi)).collect();
    let sigmas: Vec<Matrix6<f64>> = steps
        .iter()
        .map(|s| Matrix6::from_diagonal(&s.s.map(f64::exp)))
        .collect();
    let nll = cfg.kind.is_nll();
    // Forward fold, keeping (T, Sigma) before each step for the backward.
    let mut before: Vec<(Pose, Matrix6<f64>)> = Vec::with_capacity(w);
    let mut t = poses[0];
    let mut sigma = sigmas[0];
    for j in 1..w {
        before.push((t, sigma));
        if nll {
            sigma = compound(&sigma, &sigmas[j], &t, Order::Fourth);
        }
        t = t * poses[j];
    }
    let mut t_gt = gts[0];
    for g in &gts[1..] {
        t_gt = t_gt * *g;
    }
    let mut grad = vec![[0.0; 12]; w];
    let (value, mut g_t, mut g_sigma, nonpd, failed);
    if nll {
        let r = se3::log(&(t * t_gt.inverse()));
        match cholesky::factor(&sigma) {
            None => {
                return Term {
                    value: f64::NAN,
                    grad,
                    nonpd: true,
                    failed: true,
                };
            }
            Some(f) => {
                let y = cholesky::solve(&f.l, &r);
                value = r.dot(&y) + cholesky::log_det(&f.l);
                let inv = cholesky::inverse(&f.l);
                let mut g = inv - y * y.transpose();
                // Sigma' = Sigma + eps diag(Sigma): the diagonal scales by 1 + eps.
                for i in 0..6 {
                    g[(i, i)] *= 1.0 + f.jitter;
                }
                g_sigma = g;
                g_t = se3::left_jacobian_inv(&r).transpose() * (y * 2.0);
                nonpd = f.jitter > 0.0;
                failed = false;
            }
        }
    } else {
        let log_t = se3::log(&t);
        let e = log_t - se3::log(&t_gt);
        let (v, g_log) = weighted_square(&e, &cfg.axis_weights);
        value = v;
        g_t = se3::left_jacobian_inv(&log_t).transpose() * g_log;
        g_sigma = Matrix6::zeros();
        nonpd = false;
        failed = false;
    }
    // Reverse fold: T_new = T_b That_j, Sigma_new = compound(Sigma_b, Sigma_j, T_b).
    let mut g_that = vec![Vector6::zeros(); w];
    let mut g_sig = vec![Matrix6::zeros(); w];
    for j in (1..w).rev() {
        let (t_b, sigma_b) = &before[j - 1];
        g_that[j] = t_b.adjoint().transpose() * g_t;
        if nll {
            let (g1, g2, g_tb) =
                compound_backward(sigma_b, &sigmas[j], t_b, &g_sigma, Order::Fourth);
            g_sig[j] = g2;
            g_sigma = g1;
            g_t += g_tb;
        }
    }
    g_that[0] = g_t;
    g_sig[0] = g_sigma;
    for j in 0..w {
        let g_xi = se3::left_jacobian(&steps[j].xi).transpose() * g_that[j];
        let g_s = Vector6::from_fn(|i, _| g_sig[j][(i, i)] * sigmas[j][(i, i)]);
        grad[j] = pack(&g_xi, &g_s);
    }
    Term {
        value,
        grad,
        nonpd,
        failed,
    }
}

/// The whole loss over a batch: `outputs` is `[B, L, 12]`, `gt_rel` is
/// `[B, L, 4, 4]` (row-major), both flattened.
pub fn loss(
    cfg: &LossConfig,
    outputs: &[f64],
    gt_rel: &[f64],
    batch: usize,
    steps: usize,
) -> LossResult {
    assert_eq!(outputs.len(), batch * steps * 12);
    assert_eq!(gt_rel.len(), batch * steps * 16);
    let wins = if cfg.kind.composes() {
        windows(steps, cfg.window)
    } else {
        Vec::new()
    };
    let n_inc = (batch * steps) as f64;
    let n_comp = (batch * wins.len()) as f64;
    let mut grad = vec![0.0; outputs.len()];
    let (mut sum_inc, mut sum_comp) = (0.0, 0.0);
    let (mut nonpd, mut failed) = (0, 0);
    let comp_scale = if cfg.kind == LossKind::MseComposed {
        cfg.composed_weight
    } else {
        1.0
    };
    for b in 0..batch {
        let st: Vec<Step> = (0..steps)
            .map(|i| Step::from_slice(&outputs[(b * steps + i) * 12..][..12]))
            .collect();
        let gts: Vec<Pose> = (0..steps)
            .map(|i| pose_from_row_major(&gt_rel[(b * steps + i) * 16..][..16]))
            .collect();
        for i in 0..steps {
            let term = step_term(cfg, &st[i], &gts[i]);
            sum_inc += term.value;
            for c in 0..12 {
                grad[(b * steps + i) * 12 + c] += term.grad[0][c] / n_inc;
            }
        }
        for &(k, w) in &wins {
            let term = window_term(cfg, &st[k..k + w], &gts[k..k + w]);
            sum_comp += term.value;
            nonpd += term.nonpd as u32;
            failed += term.failed as u32;
            for j in 0..w {
                for c in 0..12 {
                    grad[(b * steps + k + j) * 12 + c] += comp_scale * term.grad[j][c] / n_comp;
                }
            }
        }
    }
    let l_inc = sum_inc / n_inc;
    let l_comp = if wins.is_empty() {
        0.0
    } else {
        sum_comp / n_comp
    };
    LossResult {
        loss: l_inc + comp_scale * l_comp,
        l_inc,
        l_comp,
        nonpd,
        failed,
        grad,
    }
}

/// Random network outputs `[B, L, 12]` (rho in +-1, phi in +-0.3, s in
/// [-3, 0.5]) and ground truth `[B, L, 4, 4]` near them (a left error of up
/// to 0.1 in rho and 0.03 rad in phi): test inputs for the oracle checks.
pub fn random_inputs(rng: &mut impl rand::Rng, batch: usize, steps: usize) -> (Vec<f64>, Vec<f64>) {
    let mut out = Vec::with_capacity(batch * steps * 12);
    let mut gt = Vec::with_capacity(batch * steps * 16);
    for _ in 0..batch * steps {
        let xi = Vector6::from_fn(|i, _| {
            if i < 3 {
                rng.random_range(-1.0..1.0)
            } else {
                rng.random_range(-0.3..0.3)
            }
        });
        out.extend(xi.iter());
        out.extend((0..6).map(|_| rng.random_range(-3.0..0.5)));
        let noise =
            Vector6::from_fn(|i, _| rng.random_range(-0.1..0.1) * if i < 3 { 1.0 } else { 0.3 });
        let m = (se3::exp(&noise) * se3::exp(&xi)).to_matrix();
        for r in 0..4 {
            for c in 0..4 {
                gt.push(m[(r, c)]);
            }
        }
    }
    (out, gt)
}
