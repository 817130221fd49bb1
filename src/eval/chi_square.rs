//! The chi-square distribution: its CDF (the regularized lower incomplete
//! gamma function) and quantiles, for the NEES of a d-dimensional error,
//! which is chi-square with d degrees of freedom when the covariance is right.

/// `ln Gamma(x)`, x > 0, by the Lanczos approximation (g = 7, 9 terms;
/// relative error about 1e-15), with the reflection formula below 0.5.
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// `P(a, x)`, the regularized lower incomplete gamma function: its power
/// series below `a + 1`, else one minus the continued fraction of the
/// upper function (Lentz's method); both converge fast in their ranges.
pub fn regularized_gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let log_prefix = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let (mut term, mut sum, mut n) = (1.0 / a, 1.0 / a, a);
        for _ in 0..1000 {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum * log_prefix.exp()).min(1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - log_prefix.exp() * h).max(0.0)
    }
}

/// `P(X <= x)` for X chi-square with `dof` degrees of freedom.
pub fn chi_square_cdf(x: f64, dof: usize) -> f64 {
    regularized_gamma_p(dof as f64 / 2.0, x / 2.0)
}

/// The x with `chi_square_cdf(x, dof) = p`, `0 < p < 1` (bisection on the
/// monotone CDF).
pub fn chi_square_quantile(p: f64, dof: usize) -> f64 {
    assert!(p > 0.0 && p < 1.0, "a quantile level lies in (0, 1)");
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while chi_square_cdf(hi, dof) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi_square_cdf(mid, dof) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 * hi.max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_the_tables() {
        // Published chi-square critical values (e.g. NIST's table), 4 decimals.
        for (p, dof, x) in [
            (0.95, 3, 7.8147),
            (0.95, 6, 12.5916),
            (0.025, 3, 0.2158),
            (0.975, 3, 9.3484),
            (0.025, 6, 1.2373),
            (0.975, 6, 14.4494),
            (0.5, 1, 0.4549),
            (0.99, 10, 23.2093),
        ] {
            let q = chi_square_quantile(p, dof);
            assert!((q - x).abs() < 5e-4, "chi2({dof}) quantile {p}: {q} vs {x}");
        }
    }

    #[test]
    fn the_cdf_is_the_closed_form_for_two_degrees_and_the_normal_for_one() {
        for x in [0.01, 0.3, 1.0, 2.5, 7.0, 30.0] {
            let closed = 1.0 - (-x / 2.0f64).exp();
            assert!((chi_square_cdf(x, 2) - closed).abs() < 1e-12, "{x}");
            let normal = crate::eval::gaussian::two_sided_coverage(f64::sqrt(x));
            assert!((chi_square_cdf(x, 1) - normal).abs() < 2e-7, "{x}");
        }
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
    }
}
