//! Files of flow pretraining. `last.safetensors`: every tensor of the flow
//! network (encoder and decoder) under its name, with the optimizer state in
//! the layout of `model::checkpoint` (`optim.step`, `optim.<slot>.<name>`)
//! and the config under `uvo_config`; format `uvo-flow-checkpoint-1` (not a
//! network checkpoint: `uvo train` cannot resume it). `encoder.safetensors`:
//! only the `encoder.*` tensors (with batch norm also the running statistics
//! and `num_batches_tracked`), what `model::flownets::load_encoder` reads for
//! `uvo train --init-encoder`.

use super::checkpoint::{
    read_counter, Checkpoint, OptimizerState, CONFIG_KEY, FORMAT_KEY, OPTIM_PREFIX,
    OPTIM_SETTINGS_KEY, OPTIM_STEP,
};
use super::config::NetworkConfig;
use super::flow_network::{flow_buffer_specs, flow_param_specs, ENCODER_PREFIX};
use super::params::{batches_tracked_names, Parameters};
use super::tensor_file::{StoredTensor, TensorFile};
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::Path;

pub const FLOW_FORMAT: &str = "uvo-flow-checkpoint-1";
pub const ENCODER_FORMAT: &str = "uvo-flow-encoder-1";

/// The file contents of a flow checkpoint.
pub fn flow_checkpoint_file(ck: &Checkpoint) -> Result<TensorFile> {
    let mut f = ck.to_file()?;
    f.metadata.insert(FORMAT_KEY.into(), FLOW_FORMAT.into());
    Ok(f)
}

pub fn save_flow_checkpoint(ck: &Checkpoint, path: &Path) -> Result<()> {
    flow_checkpoint_file(ck)?
        .write(path)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Reads a flow checkpoint written for `cfg`: every tensor of the flow
/// network with its shape, the optimizer state when present, nothing else.
pub fn load_flow_checkpoint(path: &Path, cfg: &NetworkConfig) -> Result<Checkpoint> {
    flow_checkpoint_from_file(&TensorFile::read(path)?, path, cfg)
}

/// [`load_flow_checkpoint`] on contents already read; `path` names them in errors.
pub fn flow_checkpoint_from_file(
    f: &TensorFile,
    path: &Path,
    cfg: &NetworkConfig,
) -> Result<Checkpoint> {
    let file = path.display();
    f.check_finite(path)?;
    if f.metadata.get(FORMAT_KEY).map(String::as_str) != Some(FLOW_FORMAT) {
        bail!("{file}: not a flow-pretraining checkpoint (metadata {FORMAT_KEY} is not {FLOW_FORMAT:?})");
    }
    let json = f
        .metadata
        .get(CONFIG_KEY)
        .with_context(|| format!("{file}: no {CONFIG_KEY:?} in the metadata"))?;
    let stored = NetworkConfig::from_json_str(json)
        .with_context(|| format!("{file}: metadata {CONFIG_KEY}"))?;
    if &stored != cfg {
        bail!("{file} was written for another network config ({}x{}, conv widths {:?}) than this run's ({}x{}, {:?})", stored.image_width, stored.image_height, stored.conv_widths, cfg.image_width, cfg.image_height, cfg.conv_widths);
    }
    let specs = flow_param_specs(cfg);
    let tensors = specs
        .iter()
        .map(|s| {
            f.f32_shaped(&s.name, &s.shape, path, "the flow network")
                .cloned()
        })
        .collect::<Result<Vec<_>>>()?;
    let names: Vec<String> = specs.into_iter().map(|s| s.name).collect();
    let buffer_specs = flow_buffer_specs(cfg);
    let buffers = buffer_specs
        .iter()
        .map(|s| {
            f.f32_shaped(&s.name, &s.shape, path, "the flow network")
                .cloned()
        })
        .collect::<Result<Vec<_>>>()?;
    let buffer_names: Vec<String> = buffer_specs.into_iter().map(|s| s.name).collect();
    let counters = batches_tracked_names(cfg);
    let mut batches_tracked = 0;
    for name in &counters {
        batches_tracked = read_counter(f, name, path)?;
    }
    if let Some(k) = f.tensors.keys().find(|k| {
        !k.starts_with(OPTIM_PREFIX)
            && !names.contains(k)
            && !buffer_names.contains(k)
            && !counters.contains(k)
    }) {
        bail!("{file}: unexpected tensor {k:?}");
    }
    let optimizer = match f.tensors.get(OPTIM_STEP) {
        None => None,
        Some(StoredTensor::I64 { data, .. }) if data.len() == 1 && data[0] >= 0 => {
            let mut slots = BTreeMap::new();
            for slot in ["m", "v", "momentum"] {
                if !f
                    .tensors
                    .contains_key(&format!("{OPTIM_PREFIX}{slot}.{}", names[0]))
                {
                    continue;
                }
                let mut ts = Vec::new();
                for (name, p) in names.iter().zip(&tensors) {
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
                slots.insert(slot.to_string(), ts);
            }
            let settings_json = f
                .metadata
                .get(OPTIM_SETTINGS_KEY)
                .cloned()
                .unwrap_or_default();
            Some(OptimizerState {
                settings_json,
                step: data[0] as u64,
                slots,
            })
        }
        Some(_) => bail!("{file}: {OPTIM_STEP} must be one non-negative int64"),
    };
    let params = Parameters {
        config: cfg.clone(),
        names,
        tensors,
        buffer_names,
        buffers,
        batches_tracked,
    };
    params
        .validate_buffers()
        .with_context(|| format!("{file}"))?;
    Ok(Checkpoint {
        params,
        optimizer,
        recalibration: None,
    })
}

/// Writes the `encoder.*` tensors of `params` (and the config, for the record).
pub fn save_encoder(params: &Parameters, path: &Path) -> Result<()> {
    let mut f = TensorFile::default();
    f.metadata
        .insert(CONFIG_KEY.into(), params.config.to_json_string());
    f.metadata.insert(FORMAT_KEY.into(), ENCODER_FORMAT.into());
    for (name, t) in params
        .names
        .iter()
        .zip(&params.tensors)
        .chain(params.buffer_names.iter().zip(&params.buffers))
    {
        if name.starts_with(ENCODER_PREFIX) {
            f.insert_f32(name.clone(), t.clone());
        }
    }
    for name in batches_tracked_names(&params.config) {
        f.tensors.insert(
            name,
            StoredTensor::I64 {
                shape: vec![],
                data: vec![params.batches_tracked as i64],
            },
        );
    }
    f.write(path)
        .with_context(|| format!("cannot write {}", path.display()))
}
