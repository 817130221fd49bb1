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

/// Training-step and inference wall time per frame pair of a network
/// (median over `reps` runs of `batch` sequences of `pairs_per_sequence`).
#[derive(Serialize, Debug, Clone)]
pub struct StepFigure {
    pub preset: String,
    pub train_ms_per_pair: f64,
    pub infer_ms_per_pair: f64,
    pub batch: usize,
    pub pairs_per_sequence: usize,
    pub reps: usize,
    pub parameters: usize,
    /// Peak device bytes of the training step (every buffer of the
    /// training network, op scratch included) and of inference.
    pub train_peak_bytes: u64,
    pub infer_peak_bytes: u64,
}

#[derive(Serialize, Debug, Clone)]
pub struct Report {
    pub adapter: AdapterSummary,
    /// How times were taken: "gpu-timestamps" or "wall-clock".
    pub timing: String,
    /// How conv2d tiles were chosen: "rules" or "autotune" (`UVO_AUTOTUNE`).
    pub conv_tiles: String,
    /// Where conv2d keeps its packed operands: "buffers" or "textures"
    /// (`ops::conv2d_operands`, `UVO_CONV_OPERANDS`).
    pub conv_operands: String,
    pub ceiling_gflops: f64,
    pub kernels: Vec<KernelFigure>,
    pub steps: Vec<StepFigure>,
    /// `uvo bench --stream`: per-frame latency of `Odometry::step`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub stream: Vec<super::stream::StreamFigure>,
}

impl Report {
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "adapter  {} ({}, {})\ntiming   {}\ntiles    {}\noperands {}\nceiling  {:.1} GFLOP/s (FMA probe)\n\n",
            self.adapter.name, self.adapter.backend, self.adapter.device_type, self.timing, self.conv_tiles, self.conv_operands, self.ceiling_gflops
        );
        s.push_str(&format!(
            "{:<18} {:>10} {:>9} {:>7}  shape\n",
            "kernel", "median ms", "GFLOP/s", "ratio"
        ));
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
        if !self.steps.is_empty() {
            s.push_str(&format!(
                "\n{:<12} {:>14} {:>14} {:>12} {:>12} {:>10} {:>10}  (wall-clock medians; peak device memory)\n",
                "network", "train ms/pair", "infer ms/pair", "batch x T", "parameters", "train MiB", "infer MiB"
            ));
            let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
            for st in &self.steps {
                s.push_str(&format!(
                    "{:<12} {:>14.2} {:>14.2} {:>12} {:>12} {:>10.1} {:>10.1}\n",
                    st.preset,
                    st.train_ms_per_pair,
                    st.infer_ms_per_pair,
                    format!("{} x {}", st.batch, st.pairs_per_sequence),
                    st.parameters,
                    mib(st.train_peak_bytes),
                    mib(st.infer_peak_bytes)
                ));
            }
        }
        if !self.stream.is_empty() {
            s.push_str(&format!(
                "\n{:<12} {:>10} {:>10} {:>10} {:>8} {:>11} {:>10}  (Odometry::step per frame, wall clock)\n",
                "stream", "median ms", "p99 ms", "max ms", "frames", "startup ms", "first ms"
            ));
            for f in &self.stream {
                s.push_str(&format!(
                    "{:<12} {:>10.2} {:>10.2} {:>10.2} {:>8} {:>11.1} {:>10.2}\n",
                    f.preset, f.median_ms, f.p99_ms, f.max_ms, f.frames, f.startup_ms, f.first_ms
                ));
            }
        }
        s
    }
}
