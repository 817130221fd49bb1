//! Every trained model run on the test (and validation, and unseen-world)
//! sequences once; the poses and covariances are written to
//! `DIR/predictions/LOSS-seedS/{test,val,unseen}/` (the layout of `uvo
//! infer`, its manifest naming the run and checkpoint) and kept: the tables
//! are scored from these files, which a later reproduction reuses.

use super::plan::Evaluated;
use super::runs::TrainedModel;
use crate::data::cache::FrameStack;
use crate::data::sequences::{open_sequence, sequence_frames};
use crate::eval::covariance_file::read_covariances;
use crate::gpu::Gpu;
use crate::infer::decode::StepEstimate;
use crate::infer::write::{commit_predictions, provenance, stage_prediction};
use crate::infer::{Predictor, SequencePrediction};
use crate::lie::pose_file::{read_poses, relative_poses};
use crate::lie::{se3, Pose};
use crate::model::{Checkpoint, NetworkConfig};
use crate::output_manifest;
use anyhow::{bail, Context, Result};
use std::path::Path;
use std::sync::Arc;

/// Steps per network call of whole-sequence inference.
const CHUNK: usize = 32;

/// A sequence's frames at the network's size and its ground truth.
pub struct LoadedSequence {
    pub name: String,
    pub frames: FrameStack,
    pub gt: Vec<Pose>,
}

pub fn load_sequences(
    root: &Path,
    names: &[String],
    cfg: &NetworkConfig,
    resize: bool,
) -> Result<Vec<LoadedSequence>> {
    names
        .iter()
        .map(|name| {
            let seq = open_sequence(root, name, cfg, resize)?;
            let gt = seq.poses_required()?.to_vec();
            Ok(LoadedSequence {
                name: name.clone(),
                frames: sequence_frames(&seq, cfg)?,
                gt,
            })
        })
        .collect()
}

pub struct ModelPredictions {
    /// One per test sequence, in the split's order.
    pub test: Vec<SequencePrediction>,
    /// One per validation sequence (the uvo models' only, for Table II's fixed interval).
    pub val: Vec<SequencePrediction>,
    /// One per sequence of the unseen world.
    pub unseen: Vec<SequencePrediction>,
}

/// What a predictions folder's manifest records of the model that wrote a
/// sequence: its run, which of its parameters and a fingerprint of the
/// checkpoint's bytes.
fn made_by(model: &TrainedModel, checkpoint: &Path) -> Result<serde_json::Value> {
    let p = provenance(checkpoint)?;
    Ok(serde_json::json!({
        "run": model.run_name(),
        "evaluated": model.evaluated,
        "checkpoint_fnv1a": p["checkpoint_fnv1a"],
        "revision": p["revision"],
    }))
}

/// Whether `dir` holds every one of `seqs`, complete and written by this
/// run's `evaluated` parameters: by the checkpoint `fingerprint` when it is
/// on this machine, by the run's name when it is not (a run recorded in an
/// earlier session). Manifests written before the choice existed are of the best.
fn recorded(
    dir: &Path,
    sequences: &[&str],
    run: &str,
    evaluated: Evaluated,
    fingerprint: Option<&serde_json::Value>,
) -> bool {
    let evaluated = serde_json::json!(evaluated);
    sequences.iter().all(|name| {
        let Ok(Some(group)) = output_manifest::group(dir, name) else {
            return false;
        };
        let by = group
            .detail
            .get("evaluated")
            .cloned()
            .unwrap_or_else(|| serde_json::json!(Evaluated::Best));
        group.detail["run"] == run
            && by == evaluated
            && fingerprint.is_none_or(|f| group.detail["checkpoint_fnv1a"] == *f)
    })
}

/// A sequence's prediction as its files hold it: the steps between the
/// KITTI poses and the step covariances (what `uvo eval` scores).
fn read_prediction(dir: &Path, name: &str) -> Result<SequencePrediction> {
    let global = read_poses(&dir.join(format!("{name}.txt")))?;
    let covariances = read_covariances(&dir.join(format!("{name}_cov.txt")), true)?;
    let steps = relative_poses(&global);
    if covariances.len() != steps.len() {
        bail!(
            "{}: {} covariances for {} steps",
            dir.join(format!("{name}_cov.txt")).display(),
            covariances.len(),
            steps.len()
        );
    }
    Ok(SequencePrediction {
        // The reproduction's models are scored as trained, not recalibrated.
        lag_correlation: Vec::new(),
        steps: steps
            .into_iter()
            .zip(covariances)
            .map(|(pose, covariance)| StepEstimate {
                xi: se3::log(&pose),
                pose,
                covariance,
            })
            .collect(),
    })
}

/// Every model's predictions on the test, validation and unseen sequences,
/// scored as written: a folder this run already wrote completely is read
/// again, not predicted (so a run recorded in an earlier session, whose
/// checkpoint is not kept here, still gives its figures), and what is
/// predicted is read back from its files, so that every table comes from the
/// files the reproduction keeps.
pub fn predict_model(
    gpu: &Arc<Gpu>,
    model: &TrainedModel,
    test: &[LoadedSequence],
    val: &[LoadedSequence],
    unseen: &[LoadedSequence],
    out: &Path,
) -> Result<ModelPredictions> {
    let run = model.run_name();
    let fingerprint = match &model.checkpoint {
        Some(ck) => Some(made_by(model, ck)?),
        None => None,
    };
    let mut predictor: Option<Predictor> = None;
    let mut run_on = |seqs: &[LoadedSequence], dir: &Path| -> Result<Vec<SequencePrediction>> {
        let id = fingerprint.as_ref().map(|f| &f["checkpoint_fnv1a"]);
        let names: Vec<&str> = seqs.iter().map(|s| s.name.as_str()).collect();
        if !recorded(dir, &names, &run, model.evaluated, id) {
            let (Some(ck), Some(detail)) = (&model.checkpoint, &fingerprint) else {
                bail!(
                    "{run}: its checkpoint is not on this machine and {} does not hold its predictions of every sequence ({}); train the run again (its options are in {})",
                    dir.display(),
                    seqs.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(", "),
                    model.run_dir.join("config.json").display()
                );
            };
            if predictor.is_none() {
                let c = Checkpoint::load(ck)?;
                let mut p = Predictor::new(gpu, &c.params.config, CHUNK, None, 0)?;
                p.set_parameters(&c.params)?;
                p.set_recalibration(c.recalibration.clone());
                predictor = Some(p);
            }
            let p = predictor.as_mut().expect("made above");
            crate::files::remove_stale_temporaries(dir);
            let staged = seqs
                .iter()
                .map(|s| {
                    let prediction = p
                        .predict(&s.frames)
                        .with_context(|| format!("{}: sequence {}", ck.display(), s.name))?;
                    stage_prediction(dir, &s.name, &prediction)
                })
                .collect::<Result<Vec<_>>>()?;
            commit_predictions(dir, staged, detail)?;
        }
        seqs.iter().map(|s| read_prediction(dir, &s.name)).collect()
    };
    let test = run_on(test, &out.join("test"))?;
    let val = run_on(val, &out.join("val"))?;
    let unseen = run_on(unseen, &out.join("unseen"))?;
    Ok(ModelPredictions { test, val, unseen })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Recorded predictions stand for the parameters that wrote them only:
    /// a best's are not taken for the final average, and a manifest of
    /// before the choice is the best's.
    #[test]
    fn recorded_predictions_are_of_the_evaluated_parameters() {
        let dir = std::env::temp_dir().join(format!("uvo-recorded-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let detail = |evaluated: Option<Evaluated>| {
            let mut d = serde_json::json!({ "run": "uvo-seed1", "checkpoint_fnv1a": "ab12" });
            if let Some(e) = evaluated {
                d["evaluated"] = serde_json::json!(e);
            }
            d
        };
        let finish = |name: &str, d: serde_json::Value| {
            let file = dir.join(format!("{name}.txt"));
            std::fs::write(&file, "1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
            output_manifest::finish_group(&dir, "uvo infer", name, &[file.as_path()], d).unwrap();
        };
        finish("14", detail(Some(Evaluated::FinalAverage)));
        finish("15", detail(Some(Evaluated::FinalAverage)));
        let average = Evaluated::FinalAverage;
        assert!(recorded(&dir, &["14", "15"], "uvo-seed1", average, None));
        let id = serde_json::json!("ab12");
        assert!(recorded(
            &dir,
            &["14", "15"],
            "uvo-seed1",
            average,
            Some(&id)
        ));
        assert!(!recorded(
            &dir,
            &["14", "15"],
            "uvo-seed1",
            Evaluated::Best,
            None
        ));
        assert!(!recorded(&dir, &["14", "15"], "uvo-seed2", average, None));
        let other = serde_json::json!("cd34");
        assert!(!recorded(&dir, &["14"], "uvo-seed1", average, Some(&other)));
        assert!(!recorded(&dir, &["14", "16"], "uvo-seed1", average, None));
        finish("16", detail(None));
        assert!(recorded(&dir, &["16"], "uvo-seed1", Evaluated::Best, None));
        assert!(!recorded(&dir, &["16"], "uvo-seed1", average, None));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
