//! f64 global average pooling over planes of `plane_size` values.

pub fn global_avg_pool(x: &[f64], planes: usize, plane_size: usize) -> Vec<f64> {
    (0..planes)
        .map(|p| x[p * plane_size..(p + 1) * plane_size].iter().sum::<f64>() / plane_size as f64)
        .collect()
}

pub fn global_avg_pool_backward(dy: &[f64], plane_size: usize) -> Vec<f64> {
    dy.iter()
        .flat_map(|&g| std::iter::repeat_n(g / plane_size as f64, plane_size))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::finite_diff::{assert_grad_close, numeric_grad, rand_vec};

    #[test]
    fn backward_matches_finite_differences() {
        let (planes, size) = (6, 7 * 13);
        let x = rand_vec(planes * size, 9);
        let g = rand_vec(planes, 10);
        let num = numeric_grad(&x, |v| {
            global_avg_pool(v, planes, size)
                .iter()
                .zip(&g)
                .map(|(a, b)| a * b)
                .sum()
        });
        assert_grad_close(&global_avg_pool_backward(&g, size), &num, 1e-7, "pool");
    }
}
