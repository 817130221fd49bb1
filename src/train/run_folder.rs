//! A run folder's resumable state, shared by `uvo train` and `uvo
//! pretrain-flow`. `last.safetensors` carries the run state (step, sampler
//! position, counters, best validation) in its own metadata, so one rename
//! makes a checkpoint and no kill can leave the weights and the state out of
//! step; `last.json` is a readable copy written after it (and what runs
//! written before the state moved into the checkpoint resume from).
//! `--resume` compares the options that decide the numbers, with paths
//! compared as what they name, not as strings.

use super::state::TrainState;
use super::weight_average::WeightAverage;
use crate::model::checkpoint::{read_counter, OPTIM_STEP};
use crate::model::network::Network;
use crate::model::tensor_file::TensorFile;
use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Metadata key of the run state in `last.safetensors`.
pub const TRAIN_STATE_KEY: &str = "uvo_train_state";
/// Key of `config.json` holding the training data's fingerprint.
pub const DATA_FINGERPRINT_KEY: &str = "data_fingerprint";

pub fn last_checkpoint_path(run: &Path) -> PathBuf {
    run.join("last.safetensors")
}

/// Without `--resume`, a folder that already holds a run is not overwritten.
pub fn refuse_existing_run(run: &Path) -> Result<()> {
    let last = last_checkpoint_path(run);
    if last.exists() {
        bail!(
            "{} already holds a run ({}); pass --resume to continue it or choose another --out",
            run.display(),
            last.display()
        );
    }
    Ok(())
}

/// The weight average at the last step (`--ema-decay`).
pub fn average_checkpoint_path(run: &Path) -> PathBuf {
    run.join("average.safetensors")
}

/// The parameters of the best validation so far.
pub fn best_checkpoint_path(run: &Path) -> PathBuf {
    run.join("best.safetensors")
}

/// Writes the network's state (and the weight average, if the run keeps
/// one) as `last.safetensors`.
pub fn save_last(
    run: &Path,
    network: &Network,
    average: Option<&WeightAverage>,
    state: &TrainState,
) -> Result<()> {
    write_last(run, state_tensors(network, average)?, state)
}

/// The network's checkpoint with the weight average, if any, beside it.
fn state_tensors(network: &Network, average: Option<&WeightAverage>) -> Result<TensorFile> {
    let mut file = network.checkpoint()?.to_file()?;
    if let Some(a) = average {
        a.insert_into(&mut file);
    }
    Ok(file)
}

pub fn state_copy_path(run: &Path) -> PathBuf {
    run.join("last.json")
}

/// Writes `file` with `state` in its metadata as `last.safetensors`, then the readable copy.
pub fn write_last(run: &Path, file: TensorFile, state: &TrainState) -> Result<()> {
    write_state_file(&last_checkpoint_path(run), file, state)?;
    state.save(&state_copy_path(run))
}

fn write_state_file(path: &Path, mut file: TensorFile, state: &TrainState) -> Result<()> {
    file.metadata
        .insert(TRAIN_STATE_KEY.into(), serde_json::to_string(state)?);
    file.write(path)
        .with_context(|| format!("cannot write checkpoint {}", path.display()))
}

/// The run's whole state at the end of its `--mean-warmup`.
pub fn warmup_checkpoint_path(run: &Path) -> PathBuf {
    run.join("warmup.safetensors")
}

/// Writes the state at the end of the warm-up, as `last.safetensors` holds
/// it, to `warmup.safetensors`.
pub fn save_warmup_end(
    run: &Path,
    network: &Network,
    average: Option<&WeightAverage>,
    state: &TrainState,
) -> Result<()> {
    let file = state_tensors(network, average)?;
    // The best so far is the warm-up's: kept beside it, as the run's own
    // best.safetensors may move on.
    let best = best_checkpoint_path(run);
    if best.is_file() {
        let bytes =
            std::fs::read(&best).with_context(|| format!("cannot read {}", best.display()))?;
        crate::files::write_atomic(&warmup_best_path(run), &bytes)?;
    }
    write_state_file(&warmup_checkpoint_path(run), file, state)
}

/// `best.safetensors` as it was at the end of the warm-up.
pub fn warmup_best_path(run: &Path) -> PathBuf {
    run.join("warmup-best.safetensors")
}

/// A checkpoint with the run state in its metadata (`last.safetensors` of
/// a current run, or `warmup.safetensors`); `what` names the option.
pub fn read_state_file(path: &Path, what: &str) -> Result<(TensorFile, TrainState)> {
    if !path.is_file() {
        bail!("{what}: {} does not exist", path.display());
    }
    let file = TensorFile::read(path).with_context(|| what.to_string())?;
    let json = file.metadata.get(TRAIN_STATE_KEY).with_context(|| {
        format!(
            "{what}: {} holds no run state ({TRAIN_STATE_KEY})",
            path.display()
        )
    })?;
    let state: TrainState = serde_json::from_str(json).with_context(|| {
        format!(
            "{what}: {}: metadata {TRAIN_STATE_KEY} is not a training state",
            path.display()
        )
    })?;
    let step = read_counter(&file, OPTIM_STEP, path).with_context(|| what.to_string())?;
    if state.applied != step {
        bail!(
            "{what}: {}: its optimizer holds {step} steps but its run state says {}",
            path.display(),
            state.applied
        );
    }
    Ok((file, state))
}

/// Options that may differ between a run and the one whose warm-up it
/// starts from: what comes after the warm-up.
/// Options that steer an invocation, not the numbers: `--resume` may
/// change them.
const INVOCATION_OPTIONS: [&str; 4] = ["resume", "progress", "stop_after", "max_seconds"];

/// A trainer's options without those of the invocation (and `also`): what
/// `config.json` records and `--resume` must find unchanged.
pub fn decisive_options(options: &impl serde::Serialize, also: &[&str]) -> Value {
    let mut v = serde_json::to_value(options).expect("options serialise");
    if let Some(o) = v.as_object_mut() {
        for k in INVOCATION_OPTIONS.iter().chain(also) {
            o.remove(*k);
        }
    }
    v
}

const AFTER_WARMUP: [&str; 4] = ["loss", "axis_weights", "bn_refresh_batches", "select_after"];

/// Refuses `--from-warmup SOURCE` when SOURCE's options differ from `new`
/// in anything the warm-up depends on (the loss after it may differ).
pub fn check_warmup_options(source: &Path, new: &Value, fingerprint: Option<&str>) -> Result<()> {
    let path = source.join("config.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("--from-warmup: cannot read {}", path.display()))?;
    let saved: Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let mut new = new.clone();
    if let (Some(n), Some(old)) = (
        new.as_object_mut(),
        saved.get("options").and_then(Value::as_object),
    ) {
        for key in AFTER_WARMUP {
            match old.get(key) {
                Some(v) => n.insert(key.to_string(), v.clone()),
                None => n.remove(key),
            };
        }
    }
    check_resume_options(source, &new, fingerprint).map_err(|e| {
        anyhow::anyhow!(
            "--from-warmup {}: {}",
            source.display(),
            format!("{e:#}").replacen("--resume: ", "", 1)
        )
    })
}

/// Copies the source run's log up to the warm-up's end and its best
/// checkpoint (chosen among the warm-up's validations) into the new run,
/// so that the new run's folder reads as if it had trained the warm-up itself.
pub fn copy_warmup_records(source: &Path, run: &Path, state: &TrainState) -> Result<()> {
    let log = source.join("metrics.jsonl");
    let text = std::fs::read_to_string(&log)
        .with_context(|| format!("--from-warmup: cannot read {}", log.display()))?;
    crate::files::write_atomic(&run.join("metrics.jsonl"), text.as_bytes())?;
    if state.best_step.is_some() {
        let best = warmup_best_path(source);
        let bytes = std::fs::read(&best)
            .with_context(|| format!("--from-warmup: cannot read {}", best.display()))?;
        crate::files::write_atomic(&best_checkpoint_path(run), &bytes)?;
    }
    Ok(())
}

/// `last.safetensors` and its run state (from its metadata, or for older
/// runs from `last.json`, which must then agree with it on the step count).
pub fn read_last(run: &Path) -> Result<(TensorFile, TrainState)> {
    let last = last_checkpoint_path(run);
    if !last.exists() {
        bail!(
            "--resume: {} does not exist (nothing to resume in {})",
            last.display(),
            run.display()
        );
    }
    let file = TensorFile::read(&last).context("--resume")?;
    if !file.tensors.contains_key(OPTIM_STEP) {
        bail!("--resume: {} has no optimizer state", last.display());
    }
    let step = read_counter(&file, OPTIM_STEP, &last).context("--resume")?;
    let state = match file.metadata.get(TRAIN_STATE_KEY) {
        Some(json) => serde_json::from_str::<TrainState>(json).with_context(|| {
            format!(
                "--resume: {}: metadata {TRAIN_STATE_KEY} is not a training state",
                last.display()
            )
        })?,
        None => {
            let copy = state_copy_path(run);
            let state = TrainState::load(&copy)?;
            if state.applied != step {
                bail!("--resume: {} holds {step} optimizer steps but {} says {}; the pair is inconsistent", last.display(), copy.display(), state.applied);
            }
            state
        }
    };
    if state.applied != step {
        bail!(
            "--resume: {}: its optimizer holds {step} steps but its run state says {}",
            last.display(),
            state.applied
        );
    }
    Ok((file, state))
}

/// Options that need not match on resume: where the run folder is (it may
/// have moved), the initial encoder or model (their weights are in the checkpoint), the
/// preset (the checkpoint's network config is compared itself), and how
/// often the run validates (validation only reads the parameters; the
/// checkpoint interval is compared, as a step with a non-finite gradient
/// goes back to the last checkpoint).
const NOT_COMPARED: [&str; 5] = [
    "out",
    "init_encoder",
    "init_model",
    "preset",
    "validate_every",
];

/// A fingerprint of the training data: each sequence's name, image count and pose file.
pub fn data_fingerprint(root: &Path, sequences: &[String]) -> String {
    // FNV-1a: stable across builds and platforms (std's hasher is not).
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for name in sequences {
        eat(name.as_bytes());
        let images =
            std::fs::read_dir(crate::data::kitti::sequence_dir(root, name).join("image_2"))
                .map(|d| d.count())
                .unwrap_or(0);
        eat(&(images as u64).to_le_bytes());
        eat(&std::fs::read(crate::data::kitti::pose_path(root, name)).unwrap_or_default());
    }
    format!("{h:016x}")
}

fn same_folder(saved: &str, given: &str) -> bool {
    saved == given
        || matches!((std::fs::canonicalize(saved), std::fs::canonicalize(given)), (Ok(a), Ok(b)) if a == b)
}

/// Refuses a resume whose decisive options differ from those in `config.json`.
/// `--data` passes when it holds the same data (the fingerprint of its
/// pose files and image counts), wherever it lies, e.g. after a move; for a
/// run written before the fingerprint, when it names the same folder.
pub fn check_resume_options(run: &Path, new: &Value, fingerprint: Option<&str>) -> Result<()> {
    let path = run.join("config.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("--resume: cannot read {}", path.display()))?;
    let saved: Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let Some(old) = saved.get("options").and_then(|o| o.as_object()) else {
        bail!("{}: no \"options\" object", path.display())
    };
    let Some(new) = new.as_object() else {
        bail!("options must be a JSON object")
    };
    let saved_fingerprint = saved.get(DATA_FINGERPRINT_KEY).and_then(Value::as_str);
    let mut differing = Vec::new();
    for (key, value) in new {
        if NOT_COMPARED.contains(&key.as_str()) {
            continue;
        }
        let old_value = old.get(key);
        let same = match (
            key.as_str(),
            old_value.and_then(Value::as_str),
            value.as_str(),
        ) {
            // Where both fingerprints are known the data decides, wherever it
            // lies: a world rendered again at the same path is other data.
            // Runs from before the fingerprint resume from the same folder.
            ("data", Some(a), Some(b)) => match (saved_fingerprint, fingerprint) {
                (Some(saved), Some(now)) => saved == now,
                _ => same_folder(a, b),
            },
            _ => old_value == Some(value),
        };
        if !same && key == "data" && saved_fingerprint.is_some() {
            differing.push(format!(
                "data (run: {}, now: {value}; the data's fingerprint differs: its pose files or image counts changed)",
                old_value.unwrap_or(&Value::Null)
            ));
        } else if !same {
            differing.push(match old_value {
                Some(o) => format!("{key} (run: {o}, now: {value})"),
                None => format!("{key} (not in the run's options)"),
            });
        }
    }
    if !differing.is_empty() {
        bail!("--resume: these options differ from the run in {} ({}): {}; resume with the same options", run.display(), path.display(), differing.join(", "));
    }
    Ok(())
}
