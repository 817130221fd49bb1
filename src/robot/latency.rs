//! Per-frame latency figures: the median (the mean of the two middle
//! values for an even count) and the 99th percentile by nearest rank (the
//! smallest value that at least 99 % of the frames do not exceed).

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Latency {
    pub frames: usize,
    pub median_ms: f64,
    pub p99_ms: f64,
}

/// None for no samples.
pub fn summarise(ms: &[f64]) -> Option<Latency> {
    if ms.is_empty() {
        return None;
    }
    let mut v = ms.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n);
    Some(Latency {
        frames: n,
        median_ms: median,
        p99_ms: v[rank - 1],
    })
}
