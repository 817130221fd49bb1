//! The one comparison of GPU (f32) results with the f64 reference: the
//! largest error against a tolerance relative to the reference's scale.

#![allow(dead_code)]

/// What the tolerance is relative to.
#[derive(Clone, Copy, Debug)]
pub enum Relative {
    /// The largest magnitude of the reference (at least `floor`): for sums
    /// whose rounding grows with the size of the whole output.
    Largest { floor: f64 },
    /// Each element's own magnitude (at least 1).
    Each,
}

/// The rounding bound of a sum of `terms` f32 products: 4 ulps per term.
pub fn f32_sum_rounding(terms: usize) -> f64 {
    4.0 * f32::EPSILON as f64 * terms as f64
}

/// Every `|got_i - want_i|` at most `tol` times the scale of `relative`;
/// prints the worst error, so that a test run shows the margin.
pub fn assert_close(what: &str, got: &[f32], want: &[f64], tol: f64, relative: Relative) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    let largest = want.iter().fold(0f64, |m, v| m.max(v.abs()));
    let scale_of = |w: f64| match relative {
        Relative::Largest { floor } => largest.max(floor),
        Relative::Each => w.abs().max(1.0),
    };
    let mut worst = 0f64;
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let err = (g as f64 - w).abs();
        let bound = tol * scale_of(w);
        assert!(
            err <= bound,
            "{what}: element {i}: got {g}, reference {w} (error {err:e}, bound {bound:e})"
        );
        worst = worst.max(err / scale_of(w));
    }
    eprintln!("{what}: largest relative error {worst:.2e} (tolerance {tol:.2e})");
}

/// The same for f32 references (checkpoints written by an earlier build).
pub fn assert_close_f32(what: &str, got: &[f32], want: &[f32], tol: f32, relative: Relative) {
    let want: Vec<f64> = want.iter().map(|&w| w as f64).collect();
    assert_close(what, got, &want, tol as f64, relative);
}
