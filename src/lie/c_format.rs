//! Numbers as C's `printf("%.*e")` writes them (`7.188560000000e+02`): the
//! form of KITTI's pose, calibration and times files. Rust's `{:e}` gives
//! `7.18856e2`, which C readers accept but which diffs badly against the
//! devkit's own files, so every KITTI-format writer goes through here.

/// C's `%.{digits}e`: mantissa with `digits` decimals, exponent signed and at
/// least two digits. Negative zero (e.g. `-fx * 0`) prints as plain zero, as
/// in KITTI's files; infinities and NaN print as Rust writes them.
pub fn format_c_exp(v: f64, digits: usize) -> String {
    let v = if v == 0.0 { 0.0 } else { v };
    let s = format!("{:.*e}", digits, v);
    match s.split_once('e') {
        Some((mantissa, exp)) => {
            let e: i32 = exp.parse().unwrap_or(0);
            format!("{mantissa}e{}{:02}", if e < 0 { '-' } else { '+' }, e.abs())
        }
        None => s,
    }
}
