//! The benchmark report of issue 9: adapter, measured ceiling, and per
//! kernel and shape the median time, GFLOP/s and ratio to the ceiling.

use serde::Serialize;

#[derive(Serialize, Debug, Clone)]
pub struct AdapterSummary {
    pub name: String,
    pub backend: String,
    pub device_type: String,
}

#[derive(Serialize, Debug, Clone)]
pub struct KernelFigure {
    pub name: String,
    pub shape: String,
    pub median_ms: f64,
    pub gflops: f64,
    pub ratio_to_ceiling: f64,
    /// Timed replays behind the median.
    pub replays: usize,
}

/// Training / inference time per frame pair of a network preset (filled by
/// the network benchmarks; empty until they exist).
#[derive(Serialize, Debug, Clone)]
pub struct StepFigure {
    pub preset: String,
    pub train_ms_per_pair: f64,
    pub infer_ms_per_pair: f64,
}

#[derive(Serialize, Debug, Clone)]
pub struct Report {
    pub adapter: AdapterSummary,
    /// How times were taken: "gpu-timestamps" or "wall-clock".
    pub timing: String,
    pub ceiling_gflops: f64,
    pub kernels: Vec<KernelFigure>,
    pub steps: Vec<StepFigure>,
}

impl Report {
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "adapter  {} ({}, {})\ntiming   {}\nceiling  {:.1} GFLOP/s (FMA probe)\n\n",
            self.adapter.name, self.adapter.backend, self.adapter.device_type, self.timing, self.ceiling_gflops
        );
        s.push_str(&format!("{:<18} {:>10} {:>9} {:>7}  shape\n", "kernel", "median ms", "GFLOP/s", "ratio"));
        for k in &self.kernels {
            s.push_str(&format!(
                "{:<18} {:>10.3} {:>9.2} {:>6.1}%  {}\n",
                k.name,
                k.median_ms,
                k.gflops,
                100.0 * k.ratio_to_ceiling,
                k.shape
            ));
        }
        s
    }
}
