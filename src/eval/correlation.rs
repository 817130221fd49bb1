//! Correlation of two series: Pearson's (how well predicted steps follow
//! the truth, per axis) and Spearman's (whether sigma moves with the error).

/// Pearson's correlation of two equally long series; None when either is
/// constant (or shorter than two).
pub fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let (sab, saa, sbb) = centred_sums(a, b)?;
    (saa > 0.0 && sbb > 0.0).then(|| sab / (saa * sbb).sqrt())
}

/// Over the common length of two series, about their means: the sums of
/// `a b`, `a a` and `b b`; None when shorter than two.
pub fn centred_sums(a: &[f64], b: &[f64]) -> Option<(f64, f64, f64)> {
    let n = a.len().min(b.len());
    if n < 2 {
        return None;
    }
    let mean = |v: &[f64]| v[..n].iter().sum::<f64>() / n as f64;
    let (ma, mb) = (mean(a), mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (da, db) = (a[i] - ma, b[i] - mb);
        sab += da * db;
        saa += da * da;
        sbb += db * db;
    }
    Some((sab, saa, sbb))
}

/// Ranks from 1, ties given their mean rank.
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for k in &idx[i..=j] {
            r[*k] = rank;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation; none when either series is constant or shorter than two.
pub fn spearman(a: &[f64], b: &[f64]) -> Option<f64> {
    pearson(&ranks(a), &ranks(b))
}
