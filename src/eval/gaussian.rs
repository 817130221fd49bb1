//! The standard normal distribution: the error function and the two-sided
//! interval `+-k sigma` that holds a given probability.

/// `erf(x)`, from the complementary error function's Chebyshev-fitted form
/// (Numerical Recipes' `erfcc`, fractional error below 1.2e-7): ample for
/// coverage figures whose sampling error is far larger.
pub fn erf(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let erfc = t * poly.exp();
    if x >= 0.0 {
        1.0 - erfc
    } else {
        erfc - 1.0
    }
}

/// Probability that a standard normal lies within `+-k`.
pub fn two_sided_coverage(k: f64) -> f64 {
    erf(k / std::f64::consts::SQRT_2)
}

/// The `k` with `P(|z| <= k) = p` for a standard normal, `0 <= p < 1`
/// (bisection: monotone, exact to the tolerance, no special cases).
pub fn two_sided_k(p: f64) -> f64 {
    assert!((0.0..1.0).contains(&p), "coverage must be in [0, 1)");
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if two_sided_coverage(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 {
            break;
        }
    }
    0.5 * (lo + hi)
}
