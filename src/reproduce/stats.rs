//! Mean and spread over seeds, and how they are printed.

use serde::Serialize;

#[derive(Clone, Copy, Debug, Serialize)]
pub struct SeedStat {
    pub mean: f64,
    /// Sample standard deviation over the seeds; `None` with one seed.
    pub spread: Option<f64>,
    pub seeds: usize,
}

impl SeedStat {
    pub fn of(values: &[f64]) -> SeedStat {
        let n = values.len();
        let mean = values.iter().sum::<f64>() / n.max(1) as f64;
        let spread = (n > 1).then(|| {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        });
        SeedStat {
            mean,
            spread,
            seeds: n,
        }
    }

    /// `mean ± spread` with `decimals` decimals.
    pub fn show(&self, decimals: usize) -> String {
        match self.spread {
            Some(s) => format!("{:.decimals$} ± {:.decimals$}", self.mean, s),
            None => format!("{:.decimals$}", self.mean),
        }
    }
}
