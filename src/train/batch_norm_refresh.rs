//! Batch-norm running statistics estimated again for the weights a run
//! validates and keeps (`--bn-refresh-batches`), as stochastic weight
//! averaging re-estimates them for its averaged weights.
//!
//! Why: the running statistics follow the raw network's last batches
//! (momentum 0.1: about ten batches of 8 windows), while the validated
//! weights are an average over about 200 steps (`--ema-decay 0.995`). The
//! reproduction's validations 80 steps apart moved t_rel by 0.1-0.2x the
//! baseline with the averaged weights, nearly as much as with the raw ones
//! (docs/LEARNING.md), so the best checkpoint was chosen partly by which
//! batches the running statistics had last seen.
//!
//! The refresh runs the training network's forward (batch statistics, no
//! update) with the validated weights over the same fixed batches every
//! time, and takes each layer's running mean and variance as the plain
//! average of the batches' means and unbiased variances. The batches come
//! from the training sequences by a draw of their own (seed
//! [`REFRESH_DRAW`] ^ the run's seed), so the run's own draw is untouched.

use crate::data::sampler::WindowSource;
use crate::model::network::Network;
use crate::model::Parameters;
use anyhow::{bail, Result};

/// Mixed into the run's seed for the refresh batches' draw.
pub const REFRESH_DRAW: u64 = 0x0b4e_5f3e_54a1_ce00;

/// The fixed batches the running statistics are estimated over.
pub struct BatchNormRefresh {
    images: Vec<Vec<f32>>,
}

impl BatchNormRefresh {
    /// `batches` batches of the training windows, drawn for `seed`.
    pub fn draw(source: &WindowSource, batches: usize, seed: u64) -> Result<Self> {
        Self::from_batches(
            source
                .other_draw(seed ^ REFRESH_DRAW, batches)
                .into_iter()
                .map(|b| b.images)
                .collect(),
        )
    }

    /// Batches given as images `[B, T+1, 3, H, W]`, of the shape of the
    /// training network the refresh will run on.
    pub fn from_batches(images: Vec<Vec<f32>>) -> Result<Self> {
        if images.is_empty() {
            bail!("a batch-norm refresh needs at least one batch");
        }
        Ok(Self { images })
    }

    pub fn batches(&self) -> usize {
        self.images.len()
    }

    /// `params` with every batch-normalised layer's running mean and
    /// variance estimated over the refresh batches with `params`' weights.
    /// `network` is a training network of `params`' config; it holds what it
    /// held before when this returns, and its optimizer state is untouched.
    pub fn refreshed(&self, network: &Network, params: Parameters) -> Result<Parameters> {
        let before = network.parameters()?;
        let estimated = self.estimate(network, &params);
        network.set_parameters(&before)?;
        let sums = estimated?;
        let mut params = params;
        for (layer, (mean, variance)) in sums.into_iter().enumerate() {
            for (slot, values, suffix) in [
                (2 * layer, mean, ".running_mean"),
                (2 * layer + 1, variance, ".running_var"),
            ] {
                let name = params.buffer_names.get(slot).cloned().unwrap_or_default();
                if !name.ends_with(suffix) {
                    bail!("batch-norm refresh: buffer {slot} is {name:?}, not a {suffix} of layer {layer}");
                }
                let buffer = &mut params.buffers[slot];
                if buffer.data.len() != values.len() {
                    bail!(
                        "batch-norm refresh: {name} has {} channels, the network {}",
                        buffer.data.len(),
                        values.len()
                    );
                }
                buffer.data = values.into_iter().map(|v| v as f32).collect();
            }
        }
        Ok(params)
    }

    /// Per layer, the mean over the batches of the batch means and of the
    /// unbiased batch variances.
    fn estimate(
        &self,
        network: &Network,
        params: &Parameters,
    ) -> Result<Vec<(Vec<f64>, Vec<f64>)>> {
        network.set_parameters(params)?;
        let mut sums: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for images in &self.images {
            network.write_images(images)?;
            let stats = network.forward_batch_statistics()?;
            if sums.is_empty() {
                sums = stats
                    .iter()
                    .map(|s| (vec![0.0; s.mean.len()], vec![0.0; s.mean.len()]))
                    .collect();
            }
            for ((m, v), s) in sums.iter_mut().zip(&stats) {
                for (a, x) in m.iter_mut().zip(&s.mean) {
                    *a += x;
                }
                for (a, x) in v.iter_mut().zip(&s.variance) {
                    *a += x;
                }
            }
        }
        let n = self.images.len() as f64;
        for (m, v) in &mut sums {
            m.iter_mut().chain(v.iter_mut()).for_each(|x| *x /= n);
        }
        Ok(sums)
    }
}
