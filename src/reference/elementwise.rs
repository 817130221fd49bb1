//! f64 elementwise ops and their backwards.

pub fn leaky_relu(x: &[f64], slope: f64) -> Vec<f64> {
    x.iter()
        .map(|&v| if v > 0.0 { v } else { slope * v })
        .collect()
}

/// Gradient w.r.t. the input `x` for output gradient `dy` (slope 1 at 0).
pub fn leaky_relu_backward(x: &[f64], dy: &[f64], slope: f64) -> Vec<f64> {
    x.iter()
        .zip(dy)
        .map(|(&v, &g)| if v < 0.0 { slope * g } else { g })
        .collect()
}

pub fn tanh(x: &[f64]) -> Vec<f64> {
    x.iter().map(|v| v.tanh()).collect()
}

/// From the forward output `t = tanh(x)`.
pub fn tanh_backward(t: &[f64], dy: &[f64]) -> Vec<f64> {
    t.iter().zip(dy).map(|(t, g)| g * (1.0 - t * t)).collect()
}

pub fn sigmoid(x: &[f64]) -> Vec<f64> {
    x.iter().map(|v| 1.0 / (1.0 + (-v).exp())).collect()
}

/// From the forward output `s = sigmoid(x)`.
pub fn sigmoid_backward(s: &[f64], dy: &[f64]) -> Vec<f64> {
    s.iter().zip(dy).map(|(s, g)| g * s * (1.0 - s)).collect()
}

/// `x + alpha * y`
pub fn add(x: &[f64], y: &[f64], alpha: f64) -> Vec<f64> {
    x.iter().zip(y).map(|(a, b)| a + alpha * b).collect()
}

pub fn scale(x: &[f64], alpha: f64) -> Vec<f64> {
    x.iter().map(|v| alpha * v).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::finite_diff::{assert_grad_close, numeric_grad, rand_vec};

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(a, b)| a * b).sum()
    }

    #[test]
    fn backwards_match_finite_differences() {
        // Keep LeakyReLU inputs away from its kink, where FD is meaningless.
        let x: Vec<f64> = rand_vec(17, 7)
            .iter()
            .map(|v| if v.abs() < 0.05 { v + 0.1 } else { *v } * 3.0)
            .collect();
        let g = rand_vec(17, 8);
        let num = numeric_grad(&x, |v| dot(&leaky_relu(v, 0.1), &g));
        assert_grad_close(&leaky_relu_backward(&x, &g, 0.1), &num, 1e-7, "leaky_relu");
        let num = numeric_grad(&x, |v| dot(&tanh(v), &g));
        assert_grad_close(&tanh_backward(&tanh(&x), &g), &num, 1e-7, "tanh");
        let num = numeric_grad(&x, |v| dot(&sigmoid(v), &g));
        assert_grad_close(&sigmoid_backward(&sigmoid(&x), &g), &num, 1e-7, "sigmoid");
    }
}
