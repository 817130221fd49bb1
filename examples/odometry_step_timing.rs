//! The Rust side of `python/bench/odometry_step.py`: the streaming
//! `Odometry` over raw RGB8 frames, each `step` timed, so that the Python
//! binding's `Odometry.step` can be set beside it on the same frames.
//!
//! `cargo run --release --example odometry_step_timing -- CHECKPOINT FRAMES.rgb WARMUP`
//! reads the frames (concatenated, each the network's H x W x 3 bytes),
//! feeds them in order (the first only primes the stream and is not timed),
//! and prints one line: the seconds of each timed step after the first
//! WARMUP steps, as a JSON list.

use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Instant;
use uvo::gpu::Gpu;
use uvo::infer::Odometry;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [checkpoint, frames, warmup] = args.as_slice() else {
        bail!("usage: odometry_step_timing CHECKPOINT FRAMES.rgb WARMUP");
    };
    let warmup: usize = warmup.parse().context("WARMUP: a number of steps")?;
    let gpu = Gpu::new()?;
    let mut odometry = Odometry::from_file(&gpu, &PathBuf::from(checkpoint))?;
    let cfg = odometry.config();
    let size = cfg.image_width * cfg.image_height * 3;
    let bytes = std::fs::read(frames).with_context(|| format!("{frames}: cannot read"))?;
    if bytes.is_empty() || bytes.len() % size != 0 {
        bail!(
            "{frames}: {} bytes is not a whole number of {}x{} RGB frames",
            bytes.len(),
            cfg.image_width,
            cfg.image_height
        );
    }
    let mut seconds = Vec::new();
    for (i, frame) in bytes.chunks_exact(size).enumerate() {
        let start = Instant::now();
        let step = odometry.step(frame)?;
        let elapsed = start.elapsed().as_secs_f64();
        if step.is_some() && i > warmup {
            seconds.push(elapsed);
        }
    }
    println!("{}", serde_json::to_string(&seconds)?);
    Ok(())
}
