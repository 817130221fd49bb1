//! f64 reference of one LSTM layer (PyTorch semantics, gate order i, f, g, o),
//! batch-first `[B, T, ·]`, with analytic backprop through time.
//!
//! `pre = W_ih x_t + b_ih + W_hh h_{t-1} + b_hh`, split into i, f, g, o;
//! `c_t = σ(f) c_{t-1} + σ(i) tanh(g)`, `h_t = σ(o) tanh(c_t)`.

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LstmDims {
    pub batch: usize,
    pub steps: usize,
    pub input: usize,
    pub hidden: usize,
}

/// PyTorch layouts: `w_ih [4H, In]`, `w_hh [4H, H]`, biases `[4H]`.
#[derive(Clone, Debug)]
pub struct LstmWeights {
    pub w_ih: Vec<f64>,
    pub w_hh: Vec<f64>,
    pub b_ih: Vec<f64>,
    pub b_hh: Vec<f64>,
}

#[derive(Clone, Debug)]
pub struct LstmForward {
    /// `[B, T, H]`
    pub y: Vec<f64>,
    pub h_last: Vec<f64>,
    pub c_last: Vec<f64>,
    /// Activated gates `[B, T, 4H]` (σ(i), σ(f), tanh(g), σ(o)).
    pub gates: Vec<f64>,
    /// `c_{t-1}` per step `[B, T, H]`.
    pub c_prev: Vec<f64>,
    /// `h_{t-1}` per step `[B, T, H]`.
    pub h_prev: Vec<f64>,
}

#[derive(Clone, Debug)]
pub struct LstmGrads {
    pub x: Vec<f64>,
    pub w_ih: Vec<f64>,
    pub w_hh: Vec<f64>,
    pub b_ih: Vec<f64>,
    pub b_hh: Vec<f64>,
    pub h0: Vec<f64>,
    pub c0: Vec<f64>,
}

fn sigmoid(v: f64) -> f64 {
    1.0 / (1.0 + (-v).exp())
}

pub fn forward(d: LstmDims, x: &[f64], w: &LstmWeights, h0: &[f64], c0: &[f64]) -> LstmForward {
    let LstmDims {
        batch,
        steps,
        input,
        hidden: h,
    } = d;
    assert_eq!(x.len(), batch * steps * input);
    let mut out = LstmForward {
        y: vec![0.0; batch * steps * h],
        h_last: vec![0.0; batch * h],
        c_last: vec![0.0; batch * h],
        gates: vec![0.0; batch * steps * 4 * h],
        c_prev: vec![0.0; batch * steps * h],
        h_prev: vec![0.0; batch * steps * h],
    };
    for b in 0..batch {
        let mut hs = h0[b * h..(b + 1) * h].to_vec();
        let mut cs = c0[b * h..(b + 1) * h].to_vec();
        for t in 0..steps {
            let row = b * steps + t;
            let xt = &x[row * input..(row + 1) * input];
            let mut pre = vec![0.0; 4 * h];
            for (r, p) in pre.iter_mut().enumerate() {
                let mut s = w.b_ih[r] + w.b_hh[r];
                for k in 0..input {
                    s += w.w_ih[r * input + k] * xt[k];
                }
                for k in 0..h {
                    s += w.w_hh[r * h + k] * hs[k];
                }
                *p = s;
            }
            out.h_prev[row * h..(row + 1) * h].copy_from_slice(&hs);
            out.c_prev[row * h..(row + 1) * h].copy_from_slice(&cs);
            for j in 0..h {
                let (i, f, g, o) = (
                    sigmoid(pre[j]),
                    sigmoid(pre[h + j]),
                    pre[2 * h + j].tanh(),
                    sigmoid(pre[3 * h + j]),
                );
                let gate = &mut out.gates[row * 4 * h..(row + 1) * 4 * h];
                gate[j] = i;
                gate[h + j] = f;
                gate[2 * h + j] = g;
                gate[3 * h + j] = o;
                cs[j] = f * cs[j] + i * g;
                hs[j] = o * cs[j].tanh();
                out.y[row * h + j] = hs[j];
            }
        }
        out.h_last[b * h..(b + 1) * h].copy_from_slice(&hs);
        out.c_last[b * h..(b + 1) * h].copy_from_slice(&cs);
    }
    out
}

/// Gradients of `sum(y·dy) + sum(h_last·dh_last) + sum(c_last·dc_last)`.
pub fn backward(
    d: LstmDims,
    x: &[f64],
    w: &LstmWeights,
    fwd: &LstmForward,
    dy: &[f64],
    dh_last: &[f64],
    dc_last: &[f64],
) -> LstmGrads {
    let LstmDims {
        batch,
        steps,
        input,
        hidden: h,
    } = d;
    let mut g = LstmGrads {
        x: vec![0.0; batch * steps * input],
        w_ih: vec![0.0; 4 * h * input],
        w_hh: vec![0.0; 4 * h * h],
        b_ih: vec![0.0; 4 * h],
        b_hh: vec![0.0; 4 * h],
        h0: vec![0.0; batch * h],
        c0: vec![0.0; batch * h],
    };
    for b in 0..batch {
        let mut dh_next = dh_last[b * h..(b + 1) * h].to_vec();
        let mut dc_next = dc_last[b * h..(b + 1) * h].to_vec();
        for t in (0..steps).rev() {
            let row = b * steps + t;
            let gate = &fwd.gates[row * 4 * h..(row + 1) * 4 * h];
            let mut dpre = vec![0.0; 4 * h];
            for j in 0..h {
                let (i, f, gg, o) = (gate[j], gate[h + j], gate[2 * h + j], gate[3 * h + j]);
                let cp = fwd.c_prev[row * h + j];
                let c = f * cp + i * gg;
                let tc = c.tanh();
                let dh = dy[row * h + j] + dh_next[j];
                let dc = dc_next[j] + dh * o * (1.0 - tc * tc);
                dpre[j] = dc * gg * i * (1.0 - i);
                dpre[h + j] = dc * cp * f * (1.0 - f);
                dpre[2 * h + j] = dc * i * (1.0 - gg * gg);
                dpre[3 * h + j] = dh * tc * o * (1.0 - o);
                dc_next[j] = dc * f;
            }
            let xt = &x[row * input..(row + 1) * input];
            let hp = &fwd.h_prev[row * h..(row + 1) * h];
            for (r, &dp) in dpre.iter().enumerate() {
                g.b_ih[r] += dp;
                g.b_hh[r] += dp;
                for k in 0..input {
                    g.w_ih[r * input + k] += dp * xt[k];
                    g.x[row * input + k] += dp * w.w_ih[r * input + k];
                }
                for k in 0..h {
                    g.w_hh[r * h + k] += dp * hp[k];
                }
            }
            for (k, dn) in dh_next.iter_mut().enumerate() {
                *dn = (0..4 * h).map(|r| dpre[r] * w.w_hh[r * h + k]).sum();
            }
        }
        g.h0[b * h..(b + 1) * h].copy_from_slice(&dh_next);
        g.c0[b * h..(b + 1) * h].copy_from_slice(&dc_next);
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random(rng: &mut impl Rng, n: usize) -> Vec<f64> {
        (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
    }

    /// The analytic BPTT equals central differences of the forward.
    #[test]
    fn backward_matches_finite_differences() {
        let d = LstmDims {
            batch: 2,
            steps: 3,
            input: 3,
            hidden: 4,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let h = d.hidden;
        let x = random(&mut rng, d.batch * d.steps * d.input);
        let w = LstmWeights {
            w_ih: random(&mut rng, 4 * h * d.input),
            w_hh: random(&mut rng, 4 * h * h),
            b_ih: random(&mut rng, 4 * h),
            b_hh: random(&mut rng, 4 * h),
        };
        let h0 = random(&mut rng, d.batch * h);
        let c0 = random(&mut rng, d.batch * h);
        let dy = random(&mut rng, d.batch * d.steps * h);
        let dhl = random(&mut rng, d.batch * h);
        let dcl = random(&mut rng, d.batch * h);
        let objective = |x: &[f64], w: &LstmWeights, h0: &[f64], c0: &[f64]| {
            let f = forward(d, x, w, h0, c0);
            let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
            dot(&f.y, &dy) + dot(&f.h_last, &dhl) + dot(&f.c_last, &dcl)
        };
        let fwd = forward(d, &x, &w, &h0, &c0);
        let g = backward(d, &x, &w, &fwd, &dy, &dhl, &dcl);
        let eps = 1e-6;
        let check = |analytic: &[f64], perturb: &dyn Fn(usize, f64) -> f64, what: &str| {
            for (i, &a) in analytic.iter().enumerate() {
                let num = (perturb(i, eps) - perturb(i, -eps)) / (2.0 * eps);
                assert!(
                    (num - a).abs() < 1e-7 * (1.0 + a.abs()),
                    "{what}[{i}]: fd {num} vs analytic {a}"
                );
            }
        };
        check(
            &g.x,
            &|i, e| {
                let mut x2 = x.clone();
                x2[i] += e;
                objective(&x2, &w, &h0, &c0)
            },
            "x",
        );
        check(
            &g.h0,
            &|i, e| {
                let mut v = h0.clone();
                v[i] += e;
                objective(&x, &w, &v, &c0)
            },
            "h0",
        );
        check(
            &g.c0,
            &|i, e| {
                let mut v = c0.clone();
                v[i] += e;
                objective(&x, &w, &h0, &v)
            },
            "c0",
        );
        check(
            &g.w_ih,
            &|i, e| {
                let mut w2 = w.clone();
                w2.w_ih[i] += e;
                objective(&x, &w2, &h0, &c0)
            },
            "w_ih",
        );
        check(
            &g.w_hh,
            &|i, e| {
                let mut w2 = w.clone();
                w2.w_hh[i] += e;
                objective(&x, &w2, &h0, &c0)
            },
            "w_hh",
        );
        check(
            &g.b_ih,
            &|i, e| {
                let mut w2 = w.clone();
                w2.b_ih[i] += e;
                objective(&x, &w2, &h0, &c0)
            },
            "b_ih",
        );
        check(
            &g.b_hh,
            &|i, e| {
                let mut w2 = w.clone();
                w2.b_hh[i] += e;
                objective(&x, &w2, &h0, &c0)
            },
            "b_hh",
        );
    }
}
