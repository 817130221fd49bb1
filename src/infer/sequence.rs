//! Whole-sequence inference: the network on chunks of `chunk` steps, the
//! LSTM state carried from chunk to chunk (or reset every `restart_every`
//! steps, as windowed evaluation does); the last chunk is padded with its
//! final frame and the padded steps dropped.

use super::decode::{combine_samples, decode_step, StepEstimate};
use crate::data::cache::FrameStack;
use crate::data::frames::normalise_into;
use crate::gpu::Gpu;
use crate::lie::correlated_window::propagate_correlated;
use crate::lie::pose_file::chain;
use crate::lie::Pose;
use crate::model::network::{Network, NetworkOptions};
use crate::model::recalibration::Recalibration;
use crate::model::{NetworkConfig, Parameters};
use anyhow::{bail, Context, Result};
use nalgebra::Matrix6;
use std::sync::Arc;

pub struct SequencePrediction {
    pub steps: Vec<StepEstimate>,
    /// The correlation of the step errors at lags 1, 2, ... of the
    /// recalibration applied (empty: the steps independent), with which
    /// the global covariances are compounded.
    pub lag_correlation: Vec<[f64; 6]>,
}

impl SequencePrediction {
    pub fn relative_poses(&self) -> Vec<Pose> {
        self.steps.iter().map(|s| s.pose).collect()
    }
    /// Global poses, frame 0 identity.
    pub fn global_poses(&self) -> Vec<Pose> {
        chain(&self.relative_poses())
    }
    pub fn step_covariances(&self) -> Vec<Matrix6<f64>> {
        self.steps.iter().map(|s| s.covariance).collect()
    }
    /// Covariance of every global pose, 4th-order compounding (`uvo
    /// propagate`), the steps' errors correlated at `lag_correlation`.
    pub fn global_covariances(&self) -> Vec<Matrix6<f64>> {
        propagate_correlated(
            &self.global_poses(),
            &self.step_covariances(),
            &self.lag_correlation,
        )
    }
}

pub struct Predictor {
    network: Network,
    chunk: usize,
    restart_every: Option<usize>,
    mc_samples: usize,
    images: Vec<f32>,
    recalibration: Option<Recalibration>,
}

impl Predictor {
    /// `mc_samples` > 0 runs Monte Carlo dropout with that many samples (the
    /// config must have dropout); 0 runs the deterministic network.
    pub fn new(
        gpu: &Arc<Gpu>,
        cfg: &NetworkConfig,
        chunk: usize,
        restart_every: Option<usize>,
        mc_samples: usize,
    ) -> Result<Self> {
        if chunk == 0 {
            bail!("inference chunk must be at least 1 step");
        }
        if restart_every == Some(0) {
            bail!("--restart-every must be at least 1");
        }
        if mc_samples > 0 && cfg.dropout <= 0.0 {
            bail!("--mc-dropout needs a network with dropout, but this checkpoint's config has dropout 0");
        }
        // Restarts fall on chunk boundaries.
        let chunk = restart_every.map_or(chunk, |r| r.min(chunk));
        let network = Network::new(
            gpu,
            cfg,
            1,
            chunk,
            NetworkOptions {
                dropout: mc_samples > 0,
                ..NetworkOptions::default()
            },
        )?;
        let frame = 3 * cfg.image_width * cfg.image_height;
        Ok(Self {
            network,
            chunk,
            restart_every,
            mc_samples,
            images: vec![0.0; (chunk + 1) * frame],
            recalibration: None,
        })
    }

    /// The recalibration applied to every predicted covariance (a
    /// checkpoint's, `Checkpoint::recalibration`; `None`: as the network gives them).
    pub fn set_recalibration(&mut self, recalibration: Option<Recalibration>) {
        self.recalibration = recalibration;
    }

    pub fn set_parameters(&self, params: &Parameters) -> Result<()> {
        self.network.set_parameters(params)
    }

    pub fn config(&self) -> &NetworkConfig {
        &self.network.config
    }

    fn zero_state(&self) -> Result<Vec<(Vec<f32>, Vec<f32>)>> {
        let h = self.network.config.lstm_hidden;
        Ok((0..self.network.config.lstm_layers)
            .map(|_| (vec![0.0; h], vec![0.0; h]))
            .collect())
    }

    /// Predicts every step of a sequence (`frames.frames - 1` steps).
    pub fn predict(&mut self, frames: &FrameStack) -> Result<SequencePrediction> {
        let cfg = &self.network.config;
        if frames.width as usize != cfg.image_width || frames.height as usize != cfg.image_height {
            bail!(
                "frames are {}x{}, the network takes {}x{}",
                frames.width,
                frames.height,
                cfg.image_width,
                cfg.image_height
            );
        }
        if frames.frames < 2 {
            bail!("a sequence needs at least 2 frames, got {}", frames.frames);
        }
        let n_steps = frames.frames - 1;
        let frame = 3 * cfg.image_width * cfg.image_height;
        let layers = cfg.lstm_layers;
        let mut steps = Vec::with_capacity(n_steps);
        let mut states = vec![self.zero_state()?; self.mc_samples.max(1)];
        let mut done = 0;
        while done < n_steps {
            if self.restart_every.is_some_and(|r| done % r == 0) {
                states = vec![self.zero_state()?; self.mc_samples.max(1)];
            }
            let real = (n_steps - done).min(self.chunk);
            for k in 0..=self.chunk {
                let f = (done + k.min(real)).min(frames.frames - 1);
                normalise_into(
                    frames.frame(f),
                    &mut self.images[k * frame..(k + 1) * frame],
                );
            }
            self.network.write_images(&self.images)?;
            let mut per_sample: Vec<Vec<f32>> = Vec::new();
            for (s, state) in states.iter_mut().enumerate() {
                for (l, (h, c)) in state.iter().enumerate() {
                    self.network.write_initial_state(l, h, c)?;
                }
                // One fresh mask per sample and chunk, reproducible from the position.
                self.network.set_dropout_seed(
                    (done as u32)
                        .wrapping_mul(7919)
                        .wrapping_add(s as u32 * 104729 + 1),
                )?;
                // The outputs and the final states in one readback.
                let g = &self.network.graph;
                let mut read = vec![g.outputs];
                for l in 0..layers {
                    read.extend([g.h_last[l], g.c_last[l]]);
                }
                let mut got = self.network.forward_and_read(&read)?.into_iter();
                per_sample.push(got.next().context("outputs read back")?);
                if real == self.chunk {
                    for st in state.iter_mut().take(layers) {
                        let h = got.next().context("final h read back")?;
                        let c = got.next().context("final c read back")?;
                        *st = (h, c);
                    }
                }
            }
            for k in 0..real {
                let ests: Vec<StepEstimate> = per_sample
                    .iter()
                    .map(|o| decode_step(&o[k * 12..(k + 1) * 12]))
                    .collect();
                let mut step = if self.mc_samples > 0 {
                    combine_samples(&ests)
                } else {
                    ests.into_iter().next().expect("one sample")
                };
                if let Some(r) = &self.recalibration {
                    step.covariance = r.apply(&step.covariance);
                }
                steps.push(step);
            }
            done += real;
        }
        Ok(SequencePrediction {
            steps,
            lag_correlation: self
                .recalibration
                .as_ref()
                .map(|r| r.lag_correlation.clone())
                .unwrap_or_default(),
        })
    }
}
