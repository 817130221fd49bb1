//! Wall-clock timing of the network on the current adapter: forward, and a
//! full training step (forward + uvo loss + backward + Adam, one submit),
//! per frame pair. For `uvo bench-network` (and `uvo bench`).

use super::network::{Network, NetworkOptions};
use super::{NetworkConfig, Parameters};
use crate::gpu::Gpu;
use crate::ops::optim::OptimizerSettings;
use crate::ops::uvo_loss::{LossConfig, LossKind};
use anyhow::Result;
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

#[derive(Clone, Debug, Serialize)]
pub struct NetworkTiming {
    pub adapter: String,
    pub batch: usize,
    pub steps: usize,
    pub reps: usize,
    pub parameters: usize,
    /// Median over `reps` runs, divided by batch * steps.
    pub forward_ms_per_pair: f64,
    pub train_step_ms_per_pair: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

pub fn time_network(gpu: &Arc<Gpu>, cfg: &NetworkConfig, batch: usize, steps: usize, reps: usize) -> Result<NetworkTiming> {
    let loss = LossConfig::new(LossKind::Uvo, 5.min(steps.max(2)));
    let mut net = Network::new(gpu, cfg, batch, steps, NetworkOptions { backward: true, dropout: cfg.dropout > 0.0, loss: Some(loss) })?;
    net.attach_optimizer(OptimizerSettings::adam(1e-4))?;
    let params = Parameters::init(cfg, 0)?;
    net.set_parameters(&params)?;
    let n = batch * (steps + 1) * 3 * cfg.image_height * cfg.image_width;
    net.write_images(&(0..n).map(|i| ((i * 7919) % 255) as f32 / 128.0 - 1.0).collect::<Vec<_>>())?;
    let mut gt = Vec::with_capacity(batch * steps * 16);
    for _ in 0..batch * steps {
        gt.extend([1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.8, 0.0, 0.0, 0.0, 1.0]);
    }
    net.write_targets(&gt)?;
    // Warm-up: pipelines compiled, memory touched.
    net.forward()?;
    net.train_step()?;
    let pairs = (batch * steps) as f64;
    let mut fwd = Vec::new();
    let mut train = Vec::new();
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        net.forward()?;
        fwd.push(t.elapsed().as_secs_f64() * 1e3 / pairs);
        let t = Instant::now();
        net.train_step()?;
        train.push(t.elapsed().as_secs_f64() * 1e3 / pairs);
    }
    Ok(NetworkTiming {
        adapter: gpu.info.name.clone(),
        batch,
        steps,
        reps: reps.max(1),
        parameters: params.count(),
        forward_ms_per_pair: median(fwd),
        train_step_ms_per_pair: median(train),
    })
}
