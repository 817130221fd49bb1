//! Training data of flow pretraining: every consecutive frame pair of the
//! named sequences with its ground-truth flow, in memory at the network's
//! size, and batches of pairs as pure functions of (seed, batch index) (so
//! `--resume` continues exactly): a seeded permutation of all pairs per
//! epoch, and a seeded left-right mirror per item (both frames flipped, the
//! flow's columns reversed and u negated).

use super::flow_targets::{area_target, mirror};
use crate::data::cache::{load_frames, CachePolicy, FrameStack};
use crate::data::flow::{self, FlowField};
use crate::data::frames::{normalise_jittered_into, Photometric};
use crate::data::kitti::{Camera, KittiSequence};
use crate::model::flow_decoder::flow_sizes;
use crate::model::NetworkConfig;
use anyhow::{bail, Context, Result};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// One sequence: its frames and the flow of each pair (`flows[i - 1]` is the
/// flow of frame i-1 to frame i), both at the network's size.
pub struct FlowSequence {
    pub name: String,
    pub frames: FrameStack,
    pub flows: Vec<FlowField>,
}

pub struct FlowPairs {
    pub sequences: Vec<FlowSequence>,
    /// (sequence, pair i >= 1) of every pair.
    pub pairs: Vec<(u32, u32)>,
    pub width: usize,
    pub height: usize,
}

/// One batch: `pairs [N, 6, H, W]` normalised like the odometry network's
/// input, and per scale (flow6..flow2) targets `[N, 2, h, w]` in DIV_FLOW
/// units and weights `[N, 1, h, w]` = valid / (valid cells of the batch at
/// that scale), so each scale's weighted EPE is its mean over valid cells.
pub struct FlowBatch {
    pub pairs: Vec<f32>,
    pub targets: [Vec<f32>; 5],
    pub weights: [Vec<f32>; 5],
    /// (sequence, pair, mirrored) of each item.
    pub items: Vec<(usize, usize, bool)>,
}

impl FlowPairs {
    /// Reads the named sequences of a KITTI-format root; `flag` names the
    /// option in errors. Images and flow of another size than the network's
    /// are refused unless `resize` (then both are scaled, the vectors too).
    pub fn load(
        root: &Path,
        names: &[String],
        cfg: &NetworkConfig,
        resize: bool,
        flag: &str,
    ) -> Result<FlowPairs> {
        let (w, h) = (cfg.image_width, cfg.image_height);
        let mut sequences = Vec::new();
        let mut pairs = Vec::new();
        for name in names {
            let seq = KittiSequence::open(root, name, Camera::LeftColour)
                .with_context(|| format!("{flag} {name}"))?;
            if !resize && (seq.width as usize != w || seq.height as usize != h) {
                bail!("{flag} {name}: images in {} are {}x{} but the network takes {w}x{h} (pass --resize to scale images and flow)", root.display(), seq.width, seq.height);
            }
            if seq.images.len() < 2 {
                bail!(
                    "{flag} {name}: {} frame(s); a frame pair needs 2",
                    seq.images.len()
                );
            }
            // No flow folder at all: the world was rendered without --flow
            // (a missing file inside one is named by the loop below).
            if !flow::flow_path(root, name, 1).is_file() {
                bail!(
                    "{flag} {name}: no ground-truth flow ({} is missing); `uvo synth --flow` writes it with the frames",
                    flow::flow_path(root, name, 1).display()
                );
            }
            let mut flows = Vec::with_capacity(seq.images.len() - 1);
            for i in 1..seq.images.len() {
                let path = flow::flow_path(root, name, i);
                if !path.is_file() {
                    bail!("{flag} {name}: flow file {} is missing ({} frames need {} flow files; `uvo synth --flow` writes them)", path.display(), seq.images.len(), seq.images.len() - 1);
                }
                let f = flow::read_flow_png(&path).with_context(|| format!("{flag} {name}"))?;
                if (f.width, f.height) != (seq.width as usize, seq.height as usize) {
                    bail!(
                        "{}: flow is {}x{} but the frames of sequence {name} are {}x{}",
                        path.display(),
                        f.width,
                        f.height,
                        seq.width,
                        seq.height
                    );
                }
                flows.push(if (f.width, f.height) == (w, h) {
                    f
                } else {
                    f.resize(w, h)
                });
                pairs.push((sequences.len() as u32, i as u32));
            }
            let frames = load_frames(&seq, w as u32, h as u32, &CachePolicy::Off)
                .with_context(|| format!("{flag} {name}: preprocessing frames"))?;
            sequences.push(FlowSequence {
                name: name.clone(),
                frames,
                flows,
            });
        }
        if pairs.is_empty() {
            bail!("{flag}: no frame pairs");
        }
        Ok(FlowPairs {
            sequences,
            pairs,
            width: w,
            height: h,
        })
    }

    /// Pair order of one epoch.
    fn epoch_order(&self, seed: u64, epoch: u64) -> Vec<u32> {
        let mut order: Vec<u32> = (0..self.pairs.len() as u32).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(
            seed ^ epoch.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0xf1_0e5a,
        ));
        order
    }

    /// Training batch `index` of `batch` pairs.
    pub fn batch_at(
        &self,
        cfg: &NetworkConfig,
        index: u64,
        batch: usize,
        seed: u64,
        mirror_probability: f64,
    ) -> FlowBatch {
        let total = self.pairs.len() as u64;
        let mut order: Option<(u64, Vec<u32>)> = None;
        let items = (0..batch)
            .map(|k| {
                let pos = index * batch as u64 + k as u64;
                let epoch = pos / total;
                if order.as_ref().is_none_or(|(e, _)| *e != epoch) {
                    order = Some((epoch, self.epoch_order(seed, epoch)));
                }
                let (s, p) =
                    self.pairs[order.as_ref().expect("set").1[(pos % total) as usize] as usize];
                let mut rng = ChaCha8Rng::seed_from_u64(
                    seed ^ 0x3a1_7707 ^ pos.wrapping_mul(0xbf58_476d_1ce4_e5b9),
                );
                let mirrored =
                    mirror_probability > 0.0 && rng.random_bool(mirror_probability.min(1.0));
                (s as usize, p as usize, mirrored)
            })
            .collect();
        self.assemble(cfg, items)
    }

    /// Items in order, none mirrored (validation), from `first`, padded to
    /// `batch` by repeating the last pair; returns how many are real.
    pub fn in_order(&self, cfg: &NetworkConfig, first: usize, batch: usize) -> (FlowBatch, usize) {
        let real = batch.min(self.pairs.len() - first);
        let items = (0..batch).map(|k| {
            let (s, p) = self.pairs[first + k.min(real - 1)];
            (s as usize, p as usize, false)
        });
        (self.assemble(cfg, items.collect()), real)
    }

    /// The ground truth of an item at the network's size (mirrored if asked).
    pub fn flow_of(&self, sequence: usize, pair: usize, mirrored: bool) -> FlowField {
        let f = &self.sequences[sequence].flows[pair - 1];
        if mirrored {
            mirror(f)
        } else {
            f.clone()
        }
    }

    fn assemble(&self, cfg: &NetworkConfig, items: Vec<(usize, usize, bool)>) -> FlowBatch {
        let (w, h) = (self.width, self.height);
        let frame = 3 * w * h;
        let mut pairs = vec![0f32; items.len() * 2 * frame];
        let sizes = flow_sizes(cfg);
        let mut targets: [Vec<f32>; 5] = Default::default();
        let mut valid: [Vec<bool>; 5] = Default::default();
        for (item, &(s, p, mirrored)) in items.iter().enumerate() {
            let seq = &self.sequences[s];
            let at = item * 2 * frame;
            normalise_jittered_into(
                seq.frames.frame(p - 1),
                w,
                &mut pairs[at..at + frame],
                &Photometric::IDENTITY,
                mirrored,
            );
            normalise_jittered_into(
                seq.frames.frame(p),
                w,
                &mut pairs[at + frame..at + 2 * frame],
                &Photometric::IDENTITY,
                mirrored,
            );
            let f = self.flow_of(s, p, mirrored);
            for (k, &(sh, sw)) in sizes.iter().enumerate() {
                let (uv, ok) = area_target(&f, sh, sw);
                targets[k].extend(uv);
                valid[k].extend(ok);
            }
        }
        let weights = valid.map(|v| {
            let count = v.iter().filter(|&&x| x).count();
            let w = if count == 0 { 0.0 } else { 1.0 / count as f32 };
            v.iter()
                .map(|&x| if x { w } else { 0.0 })
                .collect::<Vec<f32>>()
        });
        FlowBatch {
            pairs,
            targets,
            weights,
            items,
        }
    }
}
