//! Wall-clock timing of the network on the current adapter, per frame pair:
//! a full training step (forward + uvo loss + backward + Adam, one submit)
//! and inference (the forward alone, in a plan built without backward, loss
//! or dropout, as `uvo infer` runs it). For the `"steps"` of `uvo bench`.

use super::network::{Network, NetworkOptions};
use super::{NetworkConfig, Parameters};
use crate::gpu::{allocated, Gpu};
use crate::ops::optim::OptimizerSettings;
use crate::ops::uvo_loss::{LossConfig, LossKind};
use anyhow::{bail, Result};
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
    pub train_ms_per_pair: f64,
    pub infer_ms_per_pair: f64,
    /// Device bytes of the training network (values, gradients, saved
    /// tensors, conv packing and split-K scratch, uniforms, Adam state):
    /// the executor keeps every buffer alive, so this is the step's peak.
    pub train_memory_bytes: u64,
    /// The same for the inference network.
    pub infer_memory_bytes: u64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Deterministic images in [-1, 1) and straight-ahead targets (0.8 m per
/// pair): the kernels' time does not depend on the values.
fn fill_inputs(net: &Network, cfg: &NetworkConfig, batch: usize, steps: usize) -> Result<()> {
    let n = batch * (steps + 1) * 3 * cfg.image_height * cfg.image_width;
    net.write_images(
        &(0..n)
            .map(|i| ((i * 7919) % 255) as f32 / 128.0 - 1.0)
            .collect::<Vec<_>>(),
    )
}

/// Runs `f` once to warm up (pipelines compiled, memory touched), then
/// `reps` times; the median wall time per pair.
fn time_per_pair(reps: usize, pairs: f64, f: impl Fn() -> Result<()>) -> Result<f64> {
    f()?;
    let mut ms = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t = Instant::now();
        f()?;
        ms.push(t.elapsed().as_secs_f64() * 1e3 / pairs);
    }
    Ok(median(ms))
}

pub fn time_network(
    gpu: &Arc<Gpu>,
    cfg: &NetworkConfig,
    batch: usize,
    steps: usize,
    reps: usize,
) -> Result<NetworkTiming> {
    if batch == 0 || steps == 0 || reps == 0 {
        bail!("network timing needs batch, steps and reps of at least 1 (got {batch}, {steps}, {reps})");
    }
    let params = Parameters::init(cfg, 0)?;
    let pairs = (batch * steps) as f64;

    let loss = LossConfig::new(LossKind::Uvo, 5.min(steps.max(2)));
    let (train, train_memory_bytes) = allocated::counting(|| -> Result<Network> {
        Network::training(gpu, cfg, batch, steps, loss, OptimizerSettings::adam(1e-4))
    });
    let train = train?;
    train.set_parameters(&params)?;
    fill_inputs(&train, cfg, batch, steps)?;
    let mut gt = Vec::with_capacity(batch * steps * 16);
    for _ in 0..batch * steps {
        gt.extend([
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.8, 0.0, 0.0, 0.0, 1.0,
        ]);
    }
    train.write_targets(&gt)?;
    let train_ms_per_pair = time_per_pair(reps, pairs, || train.train_step().map(|_| ()))?;
    // Free the training plan's buffers before building the inference one.
    drop(train);

    let (infer, infer_memory_bytes) =
        allocated::counting(|| Network::new(gpu, cfg, batch, steps, NetworkOptions::default()));
    let infer = infer?;
    infer.set_parameters(&params)?;
    fill_inputs(&infer, cfg, batch, steps)?;
    let infer_ms_per_pair = time_per_pair(reps, pairs, || infer.forward())?;

    Ok(NetworkTiming {
        adapter: gpu.info.name.clone(),
        batch,
        steps,
        reps,
        parameters: params.count(),
        train_ms_per_pair,
        infer_ms_per_pair,
        train_memory_bytes,
        infer_memory_bytes,
    })
}
