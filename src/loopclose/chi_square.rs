//! The chi-square distribution with 6 degrees of freedom (the dimension of a
//! pose tangent), whose CDF has a closed form for an even number of degrees:
//! `F(x) = 1 - exp(-x/2) (1 + x/2 + (x/2)^2 / 2)`.

/// `P(X <= x)` for `X ~ chi-square(6)`.
pub fn cdf6(x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let h = 0.5 * x;
    1.0 - (-h).exp() * (1.0 + h + 0.5 * h * h)
}

/// The `p` quantile of chi-square(6), `p` in (0, 1), by bisection on the CDF
/// (monotone, so 200 halvings reach f64 resolution).
pub fn quantile6(p: f64) -> Option<f64> {
    if !(p > 0.0 && p < 1.0) {
        return None;
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while cdf6(hi) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cdf6(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}
