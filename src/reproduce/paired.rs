//! Paired differences of Table I: for each other loss, the `uvo` model's
//! pooled t_rel and r_rel minus that loss's on the same seed (same head
//! initialisation and window draw), their mean and spread over the seeds,
//! and on how many seeds `uvo` is the lower. Pairing removes what the seed
//! does to every loss alike, which at three seeds is most of the spread.

use super::stats::SeedStat;
use serde::Serialize;
use std::fmt::Write as _;

/// One model's pooled figures on one set of sequences.
#[derive(Clone, Debug)]
pub struct ModelScore {
    pub loss: String,
    pub seed: u64,
    pub t_rel_pct: f64,
    pub r_deg_per_100m: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct PairedRow {
    /// The loss `uvo` is compared with.
    pub against: String,
    /// Seeds with both models.
    pub seeds: Vec<u64>,
    /// `uvo` minus the other loss (negative: `uvo` is better).
    pub t_rel_pct: SeedStat,
    pub r_deg_per_100m: SeedStat,
    /// Seeds on which `uvo`'s figure is the lower.
    pub uvo_wins_t: usize,
    pub uvo_wins_r: usize,
}

/// One row per loss other than `uvo`, in the order of `losses`.
pub fn paired_differences(scores: &[ModelScore], losses: &[&str]) -> Vec<PairedRow> {
    let of = |loss: &str, seed: u64| scores.iter().find(|s| s.loss == loss && s.seed == seed);
    losses
        .iter()
        .filter(|l| **l != "uvo")
        .map(|other| {
            let pairs: Vec<(&ModelScore, &ModelScore)> = scores
                .iter()
                .filter(|s| s.loss == "uvo")
                .filter_map(|u| of(other, u.seed).map(|o| (u, o)))
                .collect();
            let dt: Vec<f64> = pairs
                .iter()
                .map(|(u, o)| u.t_rel_pct - o.t_rel_pct)
                .collect();
            let dr: Vec<f64> = pairs
                .iter()
                .map(|(u, o)| u.r_deg_per_100m - o.r_deg_per_100m)
                .collect();
            PairedRow {
                against: other.to_string(),
                seeds: pairs.iter().map(|(u, _)| u.seed).collect(),
                t_rel_pct: SeedStat::of(&dt),
                r_deg_per_100m: SeedStat::of(&dr),
                uvo_wins_t: dt.iter().filter(|d| **d < 0.0).count(),
                uvo_wins_r: dr.iter().filter(|d| **d < 0.0).count(),
            }
        })
        .collect()
}

pub fn markdown(rows: &[PairedRow]) -> String {
    let mut s = String::from(
        "| `uvo` minus | seeds | Δ pooled t_rel (%) | uvo lower on t_rel | Δ pooled r_rel (deg/100 m) | uvo lower on r_rel |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    for r in rows {
        let n = r.seeds.len();
        let _ = writeln!(
            s,
            "| `{}` | {n} | {} | {} of {n} | {} | {} of {n} |",
            r.against,
            r.t_rel_pct.show(2),
            r.uvo_wins_t,
            r.r_deg_per_100m.show(2),
            r.uvo_wins_r,
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(loss: &str, seed: u64, t: f64, r: f64) -> ModelScore {
        ModelScore {
            loss: loss.into(),
            seed,
            t_rel_pct: t,
            r_deg_per_100m: r,
        }
    }

    #[test]
    fn differences_are_paired_by_seed_and_wins_counted() {
        let scores = [
            score("mse", 1, 10.0, 3.0),
            score("uvo", 2, 9.0, 5.0),
            score("mse", 2, 12.0, 4.0),
            score("uvo", 1, 11.0, 2.0),
            score("nll", 1, 20.0, 1.0),
        ];
        let rows = paired_differences(&scores, &["mse", "nll", "uvo"]);
        assert_eq!(rows.len(), 2);
        let mse = &rows[0];
        assert_eq!(
            (mse.against.as_str(), mse.seeds.clone()),
            ("mse", vec![2, 1])
        );
        // uvo - mse: seed 2: -3 (t), +1 (r); seed 1: +1 (t), -1 (r).
        assert!((mse.t_rel_pct.mean - (-1.0)).abs() < 1e-12);
        assert!((mse.r_deg_per_100m.mean - 0.0).abs() < 1e-12);
        assert!((mse.t_rel_pct.spread.unwrap() - 8f64.sqrt()).abs() < 1e-12);
        assert_eq!((mse.uvo_wins_t, mse.uvo_wins_r), (1, 1));
        let nll = &rows[1];
        assert_eq!(nll.seeds, vec![1]);
        assert_eq!((nll.uvo_wins_t, nll.uvo_wins_r), (1, 0));
        assert!(nll.t_rel_pct.spread.is_none());
        assert!(markdown(&rows).contains("| `mse` | 2 | -1.00 ± 2.83 | 1 of 2 |"));
    }
}
