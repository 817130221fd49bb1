//! What a robot feels (`uvo bench --stream`): the wall time of
//! [`Odometry::step`] per frame, one RGB8 frame in and the pose and
//! covariance out (batch 1, the LSTM state carried on the device, batch
//! norm folded into the convolutions), as the median and the 99th
//! percentile over a stream of frames, with the start-up (plan and
//! parameters) and the first forward apart.
//!
//! The frames are a texture moving a pixel a frame, so that every step
//! computes on new data; the network's weights are its initialisation (the
//! time does not depend on them).

use crate::gpu::Gpu;
use crate::infer::Odometry;
use crate::model::{Checkpoint, NetworkConfig, Parameters};
use anyhow::{bail, Result};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// One network to stream.
#[derive(Clone, Debug)]
pub struct StreamCase {
    /// The preset name or config file as given: the report's `"preset"`.
    pub preset: String,
    pub config: NetworkConfig,
    /// Timed frames after the first forward.
    pub frames: usize,
}

#[derive(Serialize, Debug, Clone)]
pub struct StreamFigure {
    pub preset: String,
    /// Frames timed (after the priming frame and the first forward).
    pub frames: usize,
    pub median_ms: f64,
    pub p99_ms: f64,
    /// The slowest timed frame.
    pub max_ms: f64,
    /// `Odometry::new`: the inference plan compiled and the parameters uploaded.
    pub startup_ms: f64,
    /// The first frame that runs the network (the one before only primes it).
    pub first_ms: f64,
}

/// Streams `case.frames + 2` frames through a fresh [`Odometry`].
pub fn measure(gpu: &Arc<Gpu>, case: &StreamCase) -> Result<StreamFigure> {
    if case.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let cfg = &case.config;
    let t0 = Instant::now();
    let mut odometry = Odometry::new(gpu, &Checkpoint::new(Parameters::init(cfg, 1)?))?;
    let startup_ms = ms_since(t0);
    let (w, h) = (cfg.image_width, cfg.image_height);
    odometry.step(&moving_texture(w, h, 0))?;
    let t1 = Instant::now();
    odometry.step(&moving_texture(w, h, 1))?;
    let first_ms = ms_since(t1);
    let mut times = Vec::with_capacity(case.frames);
    for k in 0..case.frames {
        let frame = moving_texture(w, h, k + 2);
        let t = Instant::now();
        odometry.step(&frame)?;
        times.push(ms_since(t));
    }
    times.sort_by(f64::total_cmp);
    Ok(StreamFigure {
        preset: case.preset.clone(),
        frames: times.len(),
        median_ms: percentile(&times, 0.5),
        p99_ms: percentile(&times, 0.99),
        max_ms: times[times.len() - 1],
        startup_ms,
        first_ms,
    })
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The nearest-rank percentile of sorted values (`q` in (0, 1]).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// An RGB8 frame of a smooth texture shifted `shift` pixels to the left.
fn moving_texture(w: usize, h: usize, shift: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(3 * w * h);
    for y in 0..h {
        for x in 0..w {
            let u = (x + shift) as f32;
            let v = y as f32;
            for c in 0..3 {
                let s = (0.21 * u + 0.13 * v * (c + 1) as f32).sin() * (0.05 * u - 0.3 * v).cos();
                out.push((127.5 + 120.0 * s) as u8);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=200).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 100.0);
        assert_eq!(percentile(&v, 0.99), 198.0);
        assert_eq!(percentile(&v, 1.0), 200.0);
        assert_eq!(percentile(&[3.0], 0.99), 3.0);
    }

    #[test]
    fn the_texture_moves() {
        let (a, b) = (moving_texture(7, 3, 0), moving_texture(7, 3, 1));
        assert_eq!(a.len(), 63);
        assert_ne!(a, b);
        // Shifted by one pixel: column x + 1 of the first is column x of the second.
        assert_eq!(&a[3..6], &b[0..3]);
    }
}
