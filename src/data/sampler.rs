//! Training windows: L+1 consecutive frames (L steps) of the training
//! sequences, B windows a batch, shuffled with a seed, with the ground-truth
//! relative pose of every step `T_i = P_{i-1}^-1 P_i`, optional photometric
//! jitter, time reversal (frames backwards, every step's pose inverted) and
//! mirroring (image flipped left-right, poses conjugated by diag(-1, 1, 1)).
//!
//! Batch `b` is a pure function of (seed, b): window order is a seeded
//! permutation per epoch (with a turn balance, as many seeded weighted
//! draws: `turn_balance`) and augmentation draws from a generator seeded by
//! (seed, b, item), so a run resumed at batch b sees what it would have
//! seen. [`Sampler`] prepares batches ahead on a worker thread.

use super::cache::{load_frames, CachePolicy, FrameStack};
use super::frames::{normalise_jittered_into, Photometric};
use super::kitti::{Camera, KittiSequence};
use super::turn_balance::{balance_weights, window_turn_rate, WeightedDraw};
use crate::lie::Pose;
use anyhow::{bail, Context, Result};
use nalgebra::Matrix3;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender};
use std::sync::Arc;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SamplerConfig {
    /// Steps per window (L); a window has L+1 frames.
    pub seq_len: usize,
    /// Windows per batch (B).
    pub batch: usize,
    pub seed: u64,
    /// Frames between the starts of consecutive windows of a sequence.
    pub stride: usize,
    /// Largest frame skip: each window takes every s-th frame, s drawn
    /// uniformly from 1..=max_frame_skip (1: consecutive frames). Skips
    /// widen the spread of the speeds a batch shows, so that a network
    /// cannot fit the targets by predicting the mean speed.
    #[serde(default = "one")]
    pub max_frame_skip: usize,
    /// Photometric jitter strength (0 = off): gains within 1 +- j, contrast
    /// within 1 +- j, brightness within +- j/2.
    pub jitter: f32,
    /// Probability that a window is played backwards.
    pub reverse_probability: f64,
    /// Probability that a window is mirrored left-right. Exact for a
    /// principal point on the image centre line; KITTI's (cx = 0.49 W) makes
    /// it an approximation of about 2% of the width.
    pub mirror_probability: f64,
    /// Batches prepared ahead by the worker.
    pub prefetch: usize,
    /// Exponent of the turn-balanced draw (0: every window once an epoch,
    /// shuffled): windows are drawn with weight `share^-turn_balance`, where
    /// `share` is the fraction of windows turning at a like rate (see
    /// `turn_balance`); 1 draws every turn-rate bin equally often.
    // Left out when 0, so configurations from before the option read alike.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub turn_balance: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Default for SamplerConfig {
    fn default() -> Self {
        SamplerConfig {
            seq_len: 32,
            batch: 16,
            seed: 0,
            stride: 1,
            max_frame_skip: 1,
            jitter: 0.0,
            reverse_probability: 0.0,
            mirror_probability: 0.0,
            prefetch: 2,
            turn_balance: 0.0,
        }
    }
}

/// A training sequence in memory: frames at the network size and poses.
pub struct TrainSequence {
    pub name: String,
    pub frames: FrameStack,
    pub poses: Vec<Pose>,
}

/// Where one window of a batch came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WindowInfo {
    pub sequence: usize,
    pub start: usize,
    pub reversed: bool,
    pub mirrored: bool,
    /// Frames between consecutive frames of the window.
    pub skip: usize,
}

/// One batch. `images`: `[B, L+1, 3, H, W]` normalised (see `frames`);
/// `relative`: `[B, L]` poses, step i of window b at `b * L + (i - 1)`.
pub struct Batch {
    pub index: u64,
    pub batch: usize,
    pub steps: usize,
    pub width: usize,
    pub height: usize,
    pub images: Vec<f32>,
    pub relative: Vec<Pose>,
    pub windows: Vec<WindowInfo>,
}

/// The training sequences and every window start in them.
pub struct WindowSource {
    pub sequences: Vec<TrainSequence>,
    pub windows: Vec<(u32, u32)>,
    pub config: SamplerConfig,
    /// With `turn_balance` > 0, each window's mean rotation per step (deg);
    /// empty otherwise.
    pub turn_rates: Vec<f64>,
    /// The weighted draw of windows those rates make (None: shuffled epochs).
    draw: Option<WeightedDraw>,
}

impl WindowSource {
    /// Opens and preprocesses the named sequences of a KITTI-format root.
    pub fn load(
        root: &Path,
        names: &[String],
        camera: Camera,
        width: u32,
        height: u32,
        cache: &CachePolicy,
        config: SamplerConfig,
    ) -> Result<WindowSource> {
        let mut sequences = Vec::new();
        for name in names {
            let seq = KittiSequence::open(root, name, camera)?;
            let poses = seq.poses_required()?.to_vec();
            let frames = load_frames(&seq, width, height, cache)
                .with_context(|| format!("sequence {name}: preprocessing frames"))?;
            sequences.push(TrainSequence {
                name: name.clone(),
                frames,
                poses,
            });
        }
        Self::from_sequences(sequences, config)
    }

    pub fn from_sequences(
        sequences: Vec<TrainSequence>,
        config: SamplerConfig,
    ) -> Result<WindowSource> {
        if config.seq_len == 0
            || config.batch == 0
            || config.stride == 0
            || config.max_frame_skip == 0
        {
            bail!(
                "sampler: seq_len, batch, stride and max_frame_skip must be at least 1 (got {}, {}, {}, {})",
                config.seq_len,
                config.batch,
                config.stride,
                config.max_frame_skip
            );
        }
        // Every window start leaves room for the largest skip, so any drawn skip fits.
        let span = config.seq_len * config.max_frame_skip;
        let Some(first) = sequences.first() else {
            bail!("sampler: no training sequences");
        };
        let (w, h) = (first.frames.width, first.frames.height);
        let mut windows = Vec::new();
        for (si, s) in sequences.iter().enumerate() {
            if s.frames.width != w || s.frames.height != h {
                bail!(
                    "sequence {}: frames are {}x{}, others {w}x{h}",
                    s.name,
                    s.frames.width,
                    s.frames.height
                );
            }
            if s.poses.len() != s.frames.frames {
                bail!(
                    "sequence {}: {} poses for {} frames",
                    s.name,
                    s.poses.len(),
                    s.frames.frames
                );
            }
            let mut k = 0;
            while k + span < s.frames.frames {
                windows.push((si as u32, k as u32));
                k += config.stride;
            }
        }
        if windows.is_empty() {
            bail!(
                "sampler: no sequence has the {} frames a window of {} steps (frame skip up to {}) needs",
                span + 1,
                config.seq_len,
                config.max_frame_skip
            );
        }
        if !(config.turn_balance.is_finite() && config.turn_balance >= 0.0) {
            bail!(
                "sampler: the turn balance must be a number at least 0 (got {})",
                config.turn_balance
            );
        }
        let (turn_rates, draw) = if config.turn_balance > 0.0 {
            // The rate of the consecutive frames from the window's start,
            // whatever skip a draw then takes.
            let rates: Vec<f64> = windows
                .iter()
                .map(|&(si, k)| {
                    window_turn_rate(&sequences[si as usize].poses, k as usize, config.seq_len)
                })
                .collect();
            let draw = WeightedDraw::new(&balance_weights(&rates, config.turn_balance));
            (rates, Some(draw))
        } else {
            (Vec::new(), None)
        };
        Ok(WindowSource {
            sequences,
            windows,
            config,
            turn_rates,
            draw,
        })
    }

    /// Window order of one epoch.
    pub fn epoch_order(&self, epoch: u64) -> Vec<u32> {
        self.epoch_order_of(self.config.seed, epoch)
    }

    fn epoch_order_of(&self, seed: u64, epoch: u64) -> Vec<u32> {
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed ^ epoch.wrapping_mul(0x9e3779b97f4a7c15) ^ 0x0051_de55);
        if let Some(draw) = &self.draw {
            return (0..self.windows.len())
                .map(|_| draw.index(rng.random::<f64>()) as u32)
                .collect();
        }
        let mut order: Vec<u32> = (0..self.windows.len() as u32).collect();
        order.shuffle(&mut rng);
        order
    }

    /// Batches in one epoch (the last window of an epoch flows into the next batch).
    pub fn windows_per_epoch(&self) -> usize {
        self.windows.len()
    }

    /// Builds batch `index` (pure in `index`; `order` caches an epoch's permutation).
    pub fn batch_at(&self, index: u64, order: &mut Option<(u64, Vec<u32>)>) -> Batch {
        self.batch_of_draw(self.config.seed, index, order)
    }

    /// The first `count` batches of the draw `seed` (the training draw's
    /// windows, augmentations and frame skips, from another seed): batches
    /// that see the training distribution without touching the run's own draw.
    pub fn other_draw(&self, seed: u64, count: usize) -> Vec<Batch> {
        let mut order = None;
        (0..count as u64)
            .map(|i| self.batch_of_draw(seed, i, &mut order))
            .collect()
    }

    fn batch_of_draw(&self, seed: u64, index: u64, order: &mut Option<(u64, Vec<u32>)>) -> Batch {
        let cfg = &self.config;
        let (l, b) = (cfg.seq_len, cfg.batch);
        let first = &self.sequences[0].frames;
        let (w, h) = (first.width as usize, first.height as usize);
        let frame_floats = 3 * w * h;
        let mut images = vec![0f32; b * (l + 1) * frame_floats];
        let mut relative = Vec::with_capacity(b * l);
        let mut windows = Vec::with_capacity(b);
        let total = self.windows.len() as u64;
        for item in 0..b {
            let pos = index * b as u64 + item as u64;
            let epoch = pos / total;
            if order.as_ref().is_none_or(|(e, _)| *e != epoch) {
                *order = Some((epoch, self.epoch_order_of(seed, epoch)));
            }
            let (seq_i, start) =
                self.windows[order.as_ref().expect("set").1[(pos % total) as usize] as usize];
            let seq = &self.sequences[seq_i as usize];
            let mut rng =
                ChaCha8Rng::seed_from_u64(seed ^ 0xa06_0e27 ^ pos.wrapping_mul(0xbf58476d1ce4e5b9));
            let reversed =
                cfg.reverse_probability > 0.0 && rng.random_bool(cfg.reverse_probability.min(1.0));
            let mirrored =
                cfg.mirror_probability > 0.0 && rng.random_bool(cfg.mirror_probability.min(1.0));
            let jitter = if cfg.jitter > 0.0 {
                let j = cfg.jitter;
                Photometric {
                    gain: [
                        rng.random_range(1.0 - j..1.0 + j),
                        rng.random_range(1.0 - j..1.0 + j),
                        rng.random_range(1.0 - j..1.0 + j),
                    ],
                    contrast: rng.random_range(1.0 - j..1.0 + j),
                    brightness: rng.random_range(-0.5 * j..0.5 * j),
                }
            } else {
                Photometric::IDENTITY
            };
            // Drawn last, and only when skips are on, so runs without them see what they saw before.
            let skip = if cfg.max_frame_skip > 1 {
                rng.random_range(1..=cfg.max_frame_skip)
            } else {
                1
            };
            let frames: Vec<usize> = (0..=l)
                .map(|k| {
                    if reversed {
                        start as usize + (l - k) * skip
                    } else {
                        start as usize + k * skip
                    }
                })
                .collect();
            for (k, &f) in frames.iter().enumerate() {
                let at = (item * (l + 1) + k) * frame_floats;
                normalise_jittered_into(
                    seq.frames.frame(f),
                    w,
                    &mut images[at..at + frame_floats],
                    &jitter,
                    mirrored,
                );
            }
            for k in 1..=l {
                let t = seq.poses[frames[k - 1]].inverse() * seq.poses[frames[k]];
                relative.push(if mirrored { mirror_pose(&t) } else { t });
            }
            windows.push(WindowInfo {
                sequence: seq_i as usize,
                start: start as usize,
                reversed,
                mirrored,
                skip,
            });
        }
        Batch {
            index,
            batch: b,
            steps: l,
            width: w,
            height: h,
            images,
            relative,
            windows,
        }
    }
}

fn one() -> usize {
    1
}

/// The motion seen in a left-right mirrored video: `S T S`, S = diag(-1, 1, 1).
pub fn mirror_pose(t: &Pose) -> Pose {
    let s = Matrix3::from_diagonal(&nalgebra::Vector3::new(-1.0, 1.0, 1.0));
    Pose::new(s * t.r * s, s * t.t)
}

/// Prepares batches on a worker thread, `prefetch` ahead.
pub struct Sampler {
    rx: Receiver<Batch>,
    worker: Option<std::thread::JoinHandle<()>>,
    next_index: u64,
}

impl Sampler {
    /// Starts producing from batch `start` (0 for a new run; a resumed run
    /// passes the number of batches it already consumed).
    pub fn spawn(source: Arc<WindowSource>, start: u64) -> Sampler {
        let (tx, rx): (SyncSender<Batch>, Receiver<Batch>) =
            std::sync::mpsc::sync_channel(source.config.prefetch.max(1));
        let worker = std::thread::Builder::new()
            .name("uvo-sampler".into())
            .spawn(move || {
                let mut order = None;
                let mut index = start;
                loop {
                    let batch = source.batch_at(index, &mut order);
                    if tx.send(batch).is_err() {
                        return; // the sampler was dropped
                    }
                    index += 1;
                }
            })
            .expect("cannot start the sampler thread");
        Sampler {
            rx,
            worker: Some(worker),
            next_index: start,
        }
    }

    /// The next batch (waits only if the worker is behind).
    pub fn next_batch(&mut self) -> Result<Batch> {
        let b = self.rx.recv().context("sampler worker stopped")?;
        debug_assert_eq!(b.index, self.next_index);
        self.next_index += 1;
        Ok(b)
    }

    /// Index of the batch `next_batch` returns next (for checkpoints).
    pub fn position(&self) -> u64 {
        self.next_index
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        // Unblock the worker: drop the receiver by swapping in a dead channel.
        let (_tx, dead) = std::sync::mpsc::sync_channel(1);
        let rx = std::mem::replace(&mut self.rx, dead);
        drop(rx);
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}
