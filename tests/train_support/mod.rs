//! A tiny synthetic world at the micro network's input size, for the
//! training and inference tests.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use uvo::data::synth::{generate, SynthConfig};
use uvo::gpu::Gpu;

pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uvo-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `sequences` sequences of `frames` frames at 40x24 (micro's size).
pub fn micro_world(root: &Path, sequences: usize, frames: usize, seed: u64) {
    let gpu = Gpu::shared().unwrap();
    let mut cfg = SynthConfig::new(root);
    cfg.sequences = sequences;
    cfg.frames = Some(frames);
    cfg.width = 40;
    cfg.height = 24;
    cfg.seed = seed;
    generate(&gpu, &cfg, |_| {}).unwrap();
}

/// The lines of a run's metrics log without the timing fields (which no two runs share).
pub fn step_lines(run: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            let o = v.as_object_mut().unwrap();
            o.remove("seconds");
            o.remove("frames_per_s");
            v
        })
        .collect()
}
