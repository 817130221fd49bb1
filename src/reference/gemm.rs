//! f64 GEMM and the linear layer `Y = X W^T + b` with its backward.

use crate::ops::gemm::GemmShape;

/// `op(A) op(B) (+ bias) (+ c_in if accumulate)`, as `ops::gemm::gemm`.
pub fn gemm(s: &GemmShape, a: &[f64], b: &[f64], bias: Option<&[f64]>, c_in: &[f64]) -> Vec<f64> {
    let mut c = vec![0.0; s.m * s.n];
    for i in 0..s.m {
        for j in 0..s.n {
            let mut acc = 0.0;
            for kk in 0..s.k {
                let av = if s.trans_a {
                    a[kk * s.m + i]
                } else {
                    a[i * s.k + kk]
                };
                let bv = if s.trans_b {
                    b[j * s.k + kk]
                } else {
                    b[kk * s.n + j]
                };
                acc += av * bv;
            }
            if let Some(bias) = bias {
                acc += bias[j];
            }
            if s.accumulate {
                acc += c_in[i * s.n + j];
            }
            c[i * s.n + j] = acc;
        }
    }
    c
}

/// `Y[b, o] = sum_i X[b, i] W[o, i] + bias[o]`; X is `[batch, inp]`, W is `[out, inp]`.
pub fn linear(
    batch: usize,
    inp: usize,
    out: usize,
    x: &[f64],
    w: &[f64],
    bias: &[f64],
) -> Vec<f64> {
    gemm(
        &GemmShape::new(batch, out, inp).trans_b(),
        x,
        w,
        Some(bias),
        &[],
    )
}

/// Gradients `(dX, dW, db)` of the linear layer for output gradient `dy`.
pub fn linear_backward(
    batch: usize,
    inp: usize,
    out: usize,
    x: &[f64],
    w: &[f64],
    dy: &[f64],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let dx = gemm(&GemmShape::new(batch, inp, out), dy, w, None, &[]);
    let dw = gemm(&GemmShape::new(out, inp, batch).trans_a(), dy, x, None, &[]);
    let mut db = vec![0.0; out];
    for r in 0..batch {
        for o in 0..out {
            db[o] += dy[r * out + o];
        }
    }
    (dx, dw, db)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::finite_diff::{assert_grad_close, numeric_grad, rand_vec};

    #[test]
    fn linear_backward_matches_finite_differences() {
        let (batch, inp, out) = (3, 5, 4);
        let x = rand_vec(batch * inp, 1);
        let w = rand_vec(out * inp, 2);
        let b = rand_vec(out, 3);
        let g = rand_vec(batch * out, 4);
        // Loss = <g, Y>, so dY = g.
        let loss = |x: &[f64], w: &[f64], b: &[f64]| {
            linear(batch, inp, out, x, w, b)
                .iter()
                .zip(&g)
                .map(|(y, g)| y * g)
                .sum::<f64>()
        };
        let (dx, dw, db) = linear_backward(batch, inp, out, &x, &w, &g);
        assert_grad_close(&dx, &numeric_grad(&x, |v| loss(v, &w, &b)), 1e-7, "dX");
        assert_grad_close(&dw, &numeric_grad(&w, |v| loss(&x, v, &b)), 1e-7, "dW");
        assert_grad_close(&db, &numeric_grad(&b, |v| loss(&x, &w, v)), 1e-7, "db");
    }

    #[test]
    fn transposes_agree_with_explicit_transposition() {
        let (m, n, k) = (3, 4, 5);
        let a = rand_vec(m * k, 5);
        let b = rand_vec(k * n, 6);
        let mut at = vec![0.0; m * k];
        let mut bt = vec![0.0; k * n];
        for i in 0..m {
            for kk in 0..k {
                at[kk * m + i] = a[i * k + kk];
            }
        }
        for kk in 0..k {
            for j in 0..n {
                bt[j * k + kk] = b[kk * n + j];
            }
        }
        let plain = gemm(&GemmShape::new(m, n, k), &a, &b, None, &[]);
        let both = gemm(
            &GemmShape::new(m, n, k).trans_a().trans_b(),
            &at,
            &bt,
            None,
            &[],
        );
        assert_grad_close(&both, &plain, 1e-14, "A^T B^T vs A B");
    }
}
