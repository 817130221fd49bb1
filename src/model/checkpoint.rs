//! Checkpoints: one safetensors file holding the parameters under their
//! PyTorch names and layouts, the config as JSON in the metadata under
//! `uvo_config`, and (optionally) the optimizer's state under `optim.`.
//!
//! Layout of the optimizer part: `optim.step` (I64, shape `[1]`) counts the
//! updates done; `optim.<slot>.<parameter name>` holds each per-parameter
//! state tensor (Adam: slots `m` and `v`; SGD with momentum: `momentum`); the
//! metadata key `optim` holds the optimizer's settings as JSON. A run with
//! a weight average adds `ema.<parameter name>` and `ema.updates` (see
//! `train::weight_average`), which loading passes over.
//!
//! Buffers (not trained, PyTorch's names): with `batch_norm`,
//! `encoder.<layer>.bn.running_mean` / `.running_var` (F32 `[C]`) and
//! `encoder.<layer>.bn.num_batches_tracked` (I64, shape `[]`); with
//! `standardised_targets`, `head.target_mean` / `head.target_std` (F32 `[6]`).

use super::config::NetworkConfig;
use super::params::{batches_tracked_names, buffer_specs, param_specs, Parameters};
use super::recalibration::{Recalibration, RECALIBRATION_KEY};
use super::tensor_file::{StoredTensor, TensorFile};
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::Path;

pub const CONFIG_KEY: &str = "uvo_config";
pub const FORMAT_KEY: &str = "uvo_format";
pub const FORMAT_VERSION: &str = "uvo-checkpoint-1";
pub const OPTIM_PREFIX: &str = "optim.";
pub const OPTIM_STEP: &str = "optim.step";
pub const OPTIM_SETTINGS_KEY: &str = "optim";
/// Prefix of the training run's weight average (`uvo train --ema-decay`) in
/// `last.safetensors`: run state, like the optimizer's, that readers of the
/// parameters pass over.
pub const AVERAGE_PREFIX: &str = "ema.";

pub use uvo_engine::ops::optimizer_state::OptimizerState;

#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    pub params: Parameters,
    pub optimizer: Option<OptimizerState>,
    /// A recalibration of the covariances (`uvo recalibrate`), in the
    /// metadata under `uvo_recalibration`.
    pub recalibration: Option<Recalibration>,
}

impl Checkpoint {
    pub fn new(params: Parameters) -> Self {
        Self {
            params,
            optimizer: None,
            recalibration: None,
        }
    }

    pub fn to_file(&self) -> Result<TensorFile> {
        let mut f = TensorFile::default();
        f.metadata
            .insert(CONFIG_KEY.into(), self.params.config.to_json_string());
        f.metadata.insert(FORMAT_KEY.into(), FORMAT_VERSION.into());
        if let Some(r) = &self.recalibration {
            f.metadata.insert(RECALIBRATION_KEY.into(), r.to_json());
        }
        for (name, t) in self
            .params
            .names
            .iter()
            .zip(&self.params.tensors)
            .chain(self.params.buffer_names.iter().zip(&self.params.buffers))
        {
            f.insert_f32(name.clone(), t.clone());
        }
        for name in batches_tracked_names(&self.params.config) {
            f.tensors.insert(
                name,
                StoredTensor::I64 {
                    shape: vec![],
                    data: vec![self.params.batches_tracked as i64],
                },
            );
        }
        if let Some(o) = &self.optimizer {
            f.metadata
                .insert(OPTIM_SETTINGS_KEY.into(), o.settings_json.clone());
            f.tensors.insert(
                OPTIM_STEP.into(),
                StoredTensor::I64 {
                    shape: vec![1],
                    data: vec![o.step as i64],
                },
            );
            for (slot, tensors) in &o.slots {
                if tensors.len() != self.params.names.len() {
                    bail!(
                        "optimizer slot {slot}: {} tensors for {} parameters",
                        tensors.len(),
                        self.params.names.len()
                    );
                }
                for (name, t) in self.params.names.iter().zip(tensors) {
                    f.insert_f32(format!("{OPTIM_PREFIX}{slot}.{name}"), t.clone());
                }
            }
        }
        Ok(f)
    }

    /// Writes atomically (temp file + rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        self.to_file()?
            .write(path)
            .with_context(|| format!("cannot write checkpoint {}", path.display()))
    }

    pub fn load(path: &Path) -> Result<Self> {
        Self::from_file(&TensorFile::read(path)?, path)
    }

    /// Checks the file against its own config: every parameter present with
    /// the right shape, nothing unknown.
    pub fn from_file(f: &TensorFile, path: &Path) -> Result<Self> {
        let file = path.display();
        f.check_finite(path)?;
        let json = f.metadata.get(CONFIG_KEY).with_context(|| {
            format!("{file}: no {CONFIG_KEY:?} in the metadata: not a uvo checkpoint")
        })?;
        let config = NetworkConfig::from_json_str(json)
            .with_context(|| format!("{file}: metadata {CONFIG_KEY}"))?;
        let specs = param_specs(&config);
        let tensors = specs
            .iter()
            .map(|s| f.f32_shaped(&s.name, &s.shape, path, "its config").cloned())
            .collect::<Result<Vec<_>>>()?;
        let names: Vec<String> = specs.iter().map(|s| s.name.clone()).collect();
        let buffers = buffer_specs(&config)
            .iter()
            .map(|s| f.f32_shaped(&s.name, &s.shape, path, "its config").cloned())
            .collect::<Result<Vec<_>>>()?;
        let buffer_names: Vec<String> = buffer_specs(&config).into_iter().map(|s| s.name).collect();
        let counters = batches_tracked_names(&config);
        let mut batches_tracked = None;
        for name in &counters {
            let n = read_counter(f, name, path)?;
            // PyTorch counts per layer; this network updates every layer each step.
            if batches_tracked.is_some_and(|b| b != n) {
                bail!(
                    "{file}: {name} = {n} differs from the other layers' num_batches_tracked ({})",
                    batches_tracked.unwrap_or(0)
                );
            }
            batches_tracked = Some(n);
        }
        for key in f.tensors.keys() {
            if !key.starts_with(OPTIM_PREFIX)
                && !key.starts_with(AVERAGE_PREFIX)
                && !names.contains(key)
                && !buffer_names.contains(key)
                && !counters.contains(key)
            {
                bail!(
                    "{file}: unexpected tensor {key:?} (not a parameter or buffer of this config)"
                );
            }
        }
        let params = Parameters {
            config,
            names,
            tensors,
            buffer_names,
            buffers,
            batches_tracked: batches_tracked.unwrap_or(0),
        };
        params
            .validate_buffers()
            .with_context(|| format!("{file}"))?;
        let optimizer = match f.tensors.get(OPTIM_STEP) {
            None => {
                if f.tensors.keys().any(|k| k.starts_with(OPTIM_PREFIX)) {
                    bail!("{file}: optimizer tensors present but no {OPTIM_STEP}");
                }
                None
            }
            Some(StoredTensor::I64 { data, .. }) if data.len() == 1 && data[0] >= 0 => {
                let settings_json = f
                    .metadata
                    .get(OPTIM_SETTINGS_KEY)
                    .cloned()
                    .unwrap_or_default();
                let mut slot_names: Vec<String> = Vec::new();
                for key in f
                    .tensors
                    .keys()
                    .filter(|k| k.starts_with(OPTIM_PREFIX) && *k != OPTIM_STEP)
                {
                    let rest = &key[OPTIM_PREFIX.len()..];
                    let slot = params
                        .names
                        .iter()
                        .find_map(|n| {
                            rest.strip_suffix(n.as_str())
                                .and_then(|s| s.strip_suffix('.'))
                        })
                        .with_context(|| {
                            format!("{file}: optimizer tensor {key:?} names no parameter")
                        })?;
                    if !slot_names.iter().any(|s| s == slot) {
                        slot_names.push(slot.to_string());
                    }
                }
                let mut slots = BTreeMap::new();
                for slot in slot_names {
                    let mut ts = Vec::new();
                    for (name, p) in params.names.iter().zip(&params.tensors) {
                        let key = format!("{OPTIM_PREFIX}{slot}.{name}");
                        let t = f.f32(&key, path)?;
                        if t.shape != p.shape {
                            bail!(
                                "{file}: tensor {key} has shape {:?}, its parameter {:?}",
                                t.shape,
                                p.shape
                            );
                        }
                        ts.push(t.clone());
                    }
                    slots.insert(slot, ts);
                }
                Some(OptimizerState {
                    settings_json,
                    step: data[0] as u64,
                    slots,
                })
            }
            Some(_) => bail!("{file}: {OPTIM_STEP} must be one non-negative int64"),
        };
        let recalibration = f
            .metadata
            .get(RECALIBRATION_KEY)
            .map(|text| Recalibration::from_json(text, path))
            .transpose()?;
        Ok(Self {
            params,
            optimizer,
            recalibration,
        })
    }
}

/// A non-negative I64 counter stored with shape `[]` (PyTorch) or `[1]`.
pub fn read_counter(f: &TensorFile, name: &str, path: &Path) -> Result<u64> {
    match f.tensors.get(name) {
        Some(StoredTensor::I64 { data, .. }) if data.len() == 1 && data[0] >= 0 => {
            Ok(data[0] as u64)
        }
        Some(_) => bail!(
            "{}: tensor {name:?} must be one non-negative int64",
            path.display()
        ),
        None => bail!("{}: missing tensor {name:?}", path.display()),
    }
}
