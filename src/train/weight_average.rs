//! An exponential moving average of the trained parameters (Polyak
//! averaging, `--ema-decay`). The validated network, `best.safetensors` and
//! `average.safetensors` use the averaged weights; the optimizer trains the
//! raw ones. Why: on the reproduction's split (docs/LEARNING.md) a
//! validation 80 steps after another moved t_rel by up to 0.5x the baseline
//! with the raw weights even late in the cosine schedule, so the best
//! checkpoint depended on which update a validation happened to fall after.
//! Each validation also scores the raw weights (`validation_raw`), so a
//! run's log shows what the average changed.
//!
//! The running statistics of batch norm and the target statistics are not
//! averaged: they are taken from the raw network when the averaged weights
//! are used (they are themselves running means).
//!
//! The average lives in `last.safetensors` under `ema.<parameter name>` with
//! its update count `ema.updates`, so a resumed run continues it exactly.

use crate::model::params::HostTensor;
use crate::model::tensor_file::{StoredTensor, TensorFile};
use crate::model::Parameters;
use anyhow::{bail, Context, Result};
use std::path::Path;

pub use crate::model::checkpoint::AVERAGE_PREFIX;
/// The average's update count in `last.safetensors`.
pub const AVERAGE_UPDATES: &str = "ema.updates";

#[derive(Clone, Debug, PartialEq)]
pub struct WeightAverage {
    decay: f64,
    updates: u64,
    names: Vec<String>,
    tensors: Vec<HostTensor>,
}

impl WeightAverage {
    /// An average that starts at `params` (the weights before the first step).
    pub fn start(decay: f64, params: &Parameters) -> Self {
        Self {
            decay,
            updates: 0,
            names: params.names.clone(),
            tensors: params.tensors.clone(),
        }
    }

    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The decay of the next update: short while few updates have been
    /// averaged, so that the average does not hold the initial weights for
    /// hundreds of steps (`(1 + n) / (10 + n)`, capped at `--ema-decay`).
    fn next_decay(&self) -> f64 {
        let n = self.updates as f64;
        self.decay.min((1.0 + n) / (10.0 + n))
    }

    /// Folds in the weights after an applied update.
    pub fn update(&mut self, weights: &[HostTensor]) -> Result<()> {
        if weights.len() != self.tensors.len() {
            bail!(
                "weight average: {} tensors for {} parameters",
                weights.len(),
                self.tensors.len()
            );
        }
        let d = self.next_decay();
        for ((avg, w), name) in self.tensors.iter_mut().zip(weights).zip(&self.names) {
            if avg.shape != w.shape {
                bail!(
                    "weight average: {name} has shape {:?}, the average {:?}",
                    w.shape,
                    avg.shape
                );
            }
            for (a, &x) in avg.data.iter_mut().zip(&w.data) {
                *a = (d * *a as f64 + (1.0 - d) * x as f64) as f32;
            }
        }
        self.updates += 1;
        Ok(())
    }

    /// `current` (the raw network's parameters and buffers) with the
    /// averaged weights in place of its trained tensors.
    pub fn applied_to(&self, mut current: Parameters) -> Result<Parameters> {
        if current.names != self.names {
            bail!("weight average: the network's parameters are not the averaged ones");
        }
        current.tensors = self.tensors.clone();
        Ok(current)
    }

    /// Adds the average to a checkpoint file (`last.safetensors`).
    pub fn insert_into(&self, file: &mut TensorFile) {
        for (name, t) in self.names.iter().zip(&self.tensors) {
            file.insert_f32(format!("{AVERAGE_PREFIX}{name}"), t.clone());
        }
        file.tensors.insert(
            AVERAGE_UPDATES.into(),
            StoredTensor::I64 {
                shape: vec![1],
                data: vec![self.updates as i64],
            },
        );
    }

    /// Removes the average from a checkpoint file, leaving a plain
    /// checkpoint; `None` when the file holds none.
    pub fn take_from(
        file: &mut TensorFile,
        decay: f64,
        names: &[String],
        path: &Path,
    ) -> Result<Option<Self>> {
        let keys: Vec<String> = file
            .tensors
            .keys()
            .filter(|k| k.starts_with(AVERAGE_PREFIX))
            .cloned()
            .collect();
        if keys.is_empty() {
            return Ok(None);
        }
        let updates = match file.tensors.get(AVERAGE_UPDATES) {
            Some(StoredTensor::I64 { data, .. }) if data.len() == 1 && data[0] >= 0 => {
                data[0] as u64
            }
            _ => bail!(
                "{}: the weight average has no valid {AVERAGE_UPDATES} counter",
                path.display()
            ),
        };
        let tensors = names
            .iter()
            .map(|n| {
                file.f32(&format!("{AVERAGE_PREFIX}{n}"), path)
                    .cloned()
                    .with_context(|| {
                        format!("{}: the weight average is incomplete", path.display())
                    })
            })
            .collect::<Result<Vec<_>>>()?;
        if keys.len() != names.len() + 1 {
            bail!(
                "{}: {} weight-average tensors for {} parameters",
                path.display(),
                keys.len() - 1,
                names.len()
            );
        }
        for k in keys {
            file.tensors.remove(&k);
        }
        Ok(Some(Self {
            decay,
            updates,
            names: names.to_vec(),
            tensors,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(values: &[f32]) -> Parameters {
        let cfg = crate::model::NetworkConfig::micro();
        let mut p = Parameters::init(&cfg, 1).unwrap();
        for t in &mut p.tensors {
            for (i, v) in t.data.iter_mut().enumerate() {
                *v = values[i % values.len()];
            }
        }
        p
    }

    #[test]
    fn the_average_follows_the_bias_corrected_recursion() {
        let p0 = params(&[0.0]);
        let mut avg = WeightAverage::start(0.9, &p0);
        let mut expected = 0.0f64;
        for step in 0..40u64 {
            let x = (step as f64 * 0.37).sin();
            let w: Vec<HostTensor> = p0
                .tensors
                .iter()
                .map(|t| HostTensor::new(t.shape.clone(), vec![x as f32; t.data.len()]))
                .collect();
            avg.update(&w).unwrap();
            let n = step as f64;
            let d = 0.9f64.min((1.0 + n) / (10.0 + n));
            expected = d * expected + (1.0 - d) * x;
        }
        let averaged = avg.applied_to(p0.clone()).unwrap();
        for t in &averaged.tensors {
            for v in &t.data {
                assert!((*v as f64 - expected).abs() < 1e-5, "{v} vs {expected}");
            }
        }
        assert_eq!(avg.updates(), 40);
        assert_eq!(
            averaged.buffers, p0.buffers,
            "buffers are the network's own"
        );
    }

    #[test]
    fn a_checkpoint_file_round_trips_the_average_and_is_left_plain() {
        let p0 = params(&[0.5, -1.0]);
        let mut avg = WeightAverage::start(0.99, &p0);
        avg.update(&params(&[1.0]).tensors).unwrap();
        let mut file = crate::model::Checkpoint::new(p0.clone()).to_file().unwrap();
        let plain = file.clone();
        avg.insert_into(&mut file);
        let path = Path::new("last.safetensors");
        let back = WeightAverage::take_from(&mut file, 0.99, &p0.names, path)
            .unwrap()
            .unwrap();
        assert_eq!(back, avg);
        assert_eq!(file, plain);
        assert!(WeightAverage::take_from(&mut file, 0.99, &p0.names, path)
            .unwrap()
            .is_none());
    }

    #[test]
    fn an_incomplete_average_is_refused_naming_the_file() {
        let p0 = params(&[0.5]);
        let avg = WeightAverage::start(0.99, &p0);
        let mut file = crate::model::Checkpoint::new(p0.clone()).to_file().unwrap();
        avg.insert_into(&mut file);
        let first = format!("{AVERAGE_PREFIX}{}", p0.names[0]);
        file.tensors.remove(&first);
        let err = WeightAverage::take_from(
            &mut file,
            0.99,
            &p0.names,
            Path::new("run/last.safetensors"),
        )
        .unwrap_err();
        assert!(
            format!("{err:#}").contains("run/last.safetensors"),
            "{err:#}"
        );
    }
}
