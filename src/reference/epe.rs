//! The weighted endpoint error of a two-channel flow in f64 (the oracle of
//! `ops::epe_loss`): pred and target `[n, 2, plane]`, weight `[n, plane]`,
//! `sum weight * sqrt(du^2 + dv^2 + eps)` over pixels of non-zero weight.

pub fn weighted_epe(
    n: usize,
    plane: usize,
    pred: &[f64],
    target: &[f64],
    weight: &[f64],
    eps: f64,
) -> f64 {
    let mut sum = 0.0;
    for b in 0..n {
        for i in 0..plane {
            let w = weight[b * plane + i];
            if w != 0.0 {
                let (iu, iv) = ((2 * b) * plane + i, (2 * b + 1) * plane + i);
                let (du, dv) = (pred[iu] - target[iu], pred[iv] - target[iv]);
                sum += w * (du * du + dv * dv + eps).sqrt();
            }
        }
    }
    sum
}

/// d [`weighted_epe`] / d pred, times `dloss`.
pub fn weighted_epe_backward(
    n: usize,
    plane: usize,
    pred: &[f64],
    target: &[f64],
    weight: &[f64],
    eps: f64,
    dloss: f64,
) -> Vec<f64> {
    let mut d = vec![0.0; pred.len()];
    for b in 0..n {
        for i in 0..plane {
            let w = weight[b * plane + i];
            if w != 0.0 {
                let (iu, iv) = ((2 * b) * plane + i, (2 * b + 1) * plane + i);
                let (du, dv) = (pred[iu] - target[iu], pred[iv] - target[iv]);
                let s = dloss * w / (du * du + dv * dv + eps).sqrt();
                d[iu] = s * du;
                d[iv] = s * dv;
            }
        }
    }
    d
}
