//! f64 references of the optimizer step (`ops::optim`): schedule, global
//! norm clipping, Adam / AdamW and SGD with momentum, as PyTorch defines them.

use crate::ops::optim::{Method, OptimizerSettings};

/// Learning rate at 1-based `step`: the host's schedule, which the GPU's
/// optimizer kernels must match.
pub fn scheduled_lr(s: &OptimizerSettings, step: u64) -> f64 {
    s.lr_at(step)
}

/// Host state of the reference optimizer.
#[derive(Clone, Debug)]
pub struct ReferenceOptimizer {
    pub settings: OptimizerSettings,
    pub step: u64,
    pub slot0: Vec<Vec<f64>>,
    pub slot1: Vec<Vec<f64>>,
}

impl ReferenceOptimizer {
    pub fn new(settings: OptimizerSettings, sizes: &[usize]) -> Self {
        let zeros = || sizes.iter().map(|&n| vec![0.0; n]).collect::<Vec<_>>();
        Self {
            settings,
            step: 0,
            slot0: zeros(),
            slot1: zeros(),
        }
    }

    /// One update of `params` from `grads`; returns the gradient norm before
    /// clipping. A non-finite norm skips the step (nothing changes, the
    /// counter included), as the engine's kernels do.
    pub fn step(&mut self, params: &mut [Vec<f64>], grads: &[Vec<f64>]) -> f64 {
        let s = self.settings;
        let norm = grads.iter().flatten().map(|g| g * g).sum::<f64>().sqrt();
        if !norm.is_finite() {
            return norm;
        }
        self.step += 1;
        let lr = scheduled_lr(&s, self.step);
        let clip = s.clip_norm as f64;
        let scale = if clip > 0.0 && norm > clip {
            clip / (norm + 1e-6)
        } else {
            1.0
        };
        let wd = s.weight_decay as f64;
        for (pi, (p, g)) in params.iter_mut().zip(grads).enumerate() {
            for i in 0..p.len() {
                let mut gi = g[i] * scale;
                let mut pv = p[i];
                if s.decoupled_weight_decay {
                    pv -= lr * wd * pv;
                } else {
                    gi += wd * pv;
                }
                match s.method {
                    Method::Adam { beta1, beta2, eps } => {
                        let (b1, b2) = (beta1 as f64, beta2 as f64);
                        let m = b1 * self.slot0[pi][i] + (1.0 - b1) * gi;
                        let v = b2 * self.slot1[pi][i] + (1.0 - b2) * gi * gi;
                        self.slot0[pi][i] = m;
                        self.slot1[pi][i] = v;
                        let m_hat = m / (1.0 - b1.powi(self.step as i32));
                        let v_hat = v / (1.0 - b2.powi(self.step as i32));
                        pv -= lr * m_hat / (v_hat.sqrt() + eps as f64);
                    }
                    Method::Sgd { momentum } => {
                        let b = momentum as f64 * self.slot0[pi][i] + gi;
                        self.slot0[pi][i] = b;
                        pv -= lr * b;
                    }
                }
                p[i] = pv;
            }
        }
        norm
    }
}
