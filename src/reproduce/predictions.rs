//! Every trained model run on the test (and validation, and unseen-world)
//! sequences once; the poses and covariances are written to
//! `DIR/predictions/LOSS-seedS/{test,val,unseen}/` (the layout of `uvo
//! infer`) and kept for the tables.

use super::runs::TrainedModel;
use crate::data::cache::FrameStack;
use crate::data::sequences::{open_sequence, sequence_frames};
use crate::gpu::Gpu;
use crate::infer::write::write_prediction;
use crate::infer::{Predictor, SequencePrediction};
use crate::lie::Pose;
use crate::model::{Checkpoint, NetworkConfig};
use anyhow::{Context, Result};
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

pub fn predict_model(
    gpu: &Arc<Gpu>,
    model: &TrainedModel,
    test: &[LoadedSequence],
    val: &[LoadedSequence],
    unseen: &[LoadedSequence],
    out: &Path,
) -> Result<ModelPredictions> {
    let ck = Checkpoint::load(&model.checkpoint)?;
    let mut predictor = Predictor::new(gpu, &ck.params.config, CHUNK, None, 0)?;
    predictor.set_parameters(&ck.params)?;
    predictor.set_recalibration(ck.recalibration.clone());
    let mut run = |seqs: &[LoadedSequence], dir: &Path| -> Result<Vec<SequencePrediction>> {
        seqs.iter()
            .map(|s| {
                let p = predictor.predict(&s.frames).with_context(|| {
                    format!("{}: sequence {}", model.checkpoint.display(), s.name)
                })?;
                write_prediction(dir, &s.name, &p)?;
                Ok(p)
            })
            .collect()
    };
    let test = run(test, &out.join("test"))?;
    let val = run(val, &out.join("val"))?;
    let unseen = run(unseen, &out.join("unseen"))?;
    Ok(ModelPredictions { test, val, unseen })
}
