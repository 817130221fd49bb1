//! The data of a reproduction: a synthetic world generated for it (train,
//! validation and held-out test sequences, each on its own route, and a
//! separate world of routes with revisits for loop closure), or a KITTI
//! odometry root split as in the paper.

use super::plan::WorldPlan;
use crate::data::kitti::{list_sequences, pose_path};
use crate::data::synth::{self, SynthConfig};
use crate::gpu::Gpu;
use crate::model::NetworkConfig;
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Which sequences play which part.
#[derive(Clone, Debug, Serialize)]
pub struct DataSplit {
    /// "synthetic" or "kitti".
    pub source: String,
    pub root: PathBuf,
    pub train: Vec<String>,
    pub val: Vec<String>,
    pub test: Vec<String>,
    /// Root and sequences of the loop-closure experiment.
    pub loop_root: PathBuf,
    pub loops: Vec<String>,
    /// A world of another seed the same models are scored on (synthetic only).
    pub unseen: Option<UnseenWorld>,
    /// Images of another size than the network's are scaled (KITTI).
    pub resize: bool,
    /// Equivalent `uvo synth` commands (synthetic only).
    pub commands: Vec<String>,
    /// Seconds spent rendering here (0 when an earlier run's world was reused).
    pub render_seconds: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct UnseenWorld {
    pub root: PathBuf,
    pub sequences: Vec<String>,
    pub seed: u64,
}

pub const KITTI_TRAIN: [&str; 7] = ["00", "01", "02", "03", "04", "05", "06"];
pub const KITTI_VAL: [&str; 1] = ["07"];
pub const KITTI_TEST: [&str; 3] = ["08", "09", "10"];
pub const KITTI_LOOPS: [&str; 2] = ["13", "15"];

fn names(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

/// The paper's split of a KITTI odometry root: every sequence must be there,
/// and 00-10 need ground-truth poses (13 and 15 have none in the public
/// benchmark; Table III then has no rows for them).
pub fn kitti_split(root: &Path) -> Result<DataSplit> {
    let root = std::path::absolute(root).with_context(|| format!("--kitti {}", root.display()))?;
    if !root.join("sequences").is_dir() {
        bail!("--kitti {}: no sequences/ folder (expected the KITTI odometry layout ROOT/sequences/NN/image_2, ROOT/poses/NN.txt)", root.display());
    }
    let known = list_sequences(&root)?;
    let all: Vec<&str> = KITTI_TRAIN
        .iter()
        .chain(&KITTI_VAL)
        .chain(&KITTI_TEST)
        .chain(&KITTI_LOOPS)
        .copied()
        .collect();
    let missing: Vec<&str> = all
        .iter()
        .copied()
        .filter(|n| !known.iter().any(|k| k == n))
        .collect();
    if !missing.is_empty() {
        bail!("--kitti {}: sequences {} are missing under sequences/ (reproduce needs 00-10, 13 and 15)", root.display(), missing.join(", "));
    }
    let without_poses: Vec<String> = KITTI_TRAIN
        .iter()
        .chain(&KITTI_VAL)
        .chain(&KITTI_TEST)
        .map(|n| pose_path(&root, n))
        .filter(|p| !p.is_file())
        .map(|p| p.display().to_string())
        .collect();
    if !without_poses.is_empty() {
        bail!(
            "--kitti {}: ground-truth poses missing: {}",
            root.display(),
            without_poses.join(", ")
        );
    }
    Ok(DataSplit {
        source: "kitti".into(),
        root: root.clone(),
        train: names(&KITTI_TRAIN),
        val: names(&KITTI_VAL),
        test: names(&KITTI_TEST),
        loop_root: root,
        loops: names(&KITTI_LOOPS),
        unseen: None,
        resize: true,
        commands: vec![],
        render_seconds: 0.0,
    })
}

/// The seed of the unseen world: another hash of the plan's seed, as
/// `uvo demo` draws a fresh world.
fn unseen_world_seed(seed: u64) -> u64 {
    loop_world_seed(seed ^ 0x0005_eed0_fa11_ce11)
}

/// The seed of the loop world: a different hash of the plan's seed, so its
/// routes share nothing with the training world's.
fn loop_world_seed(seed: u64) -> u64 {
    let mut z = seed ^ 0x100b_c105_e000_0001;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn synth_command(cfg: &SynthConfig) -> String {
    format!(
        "uvo synth --out {} --sequences {} --frames {} --size {}x{} --seed {}{}",
        cfg.out.display(),
        cfg.sequences,
        cfg.frames.unwrap_or(synth::DEFAULT_FRAMES),
        cfg.width,
        cfg.height,
        cfg.seed,
        if cfg.loops { " --loops" } else { "" }
    )
}

/// Whether `root/synth.json` records exactly this configuration and every
/// sequence is there: then an interrupted reproduction reuses it.
fn already_generated(cfg: &SynthConfig) -> bool {
    let Ok(text) = std::fs::read_to_string(cfg.out.join("synth.json")) else {
        return false;
    };
    let Ok(saved) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    let Ok(wanted) = serde_json::to_value(cfg) else {
        return false;
    };
    let complete = (0..cfg.sequences)
        .all(|i| pose_path(&cfg.out, &synth::sequence_name(cfg.first_sequence + i)).is_file());
    saved.get("config") == Some(&wanted) && complete
}

/// Generates (or reuses) one world; returns the seconds spent rendering.
fn generate_world(gpu: &Gpu, cfg: &SynthConfig) -> Result<f64> {
    if already_generated(cfg) {
        eprintln!("uvo reproduce: reusing the world in {}", cfg.out.display());
        return Ok(0.0);
    }
    eprintln!(
        "uvo reproduce: rendering {} sequences of {} frames into {}",
        cfg.sequences,
        cfg.frames.unwrap_or(0),
        cfg.out.display()
    );
    let t = std::time::Instant::now();
    // The reproduction's folder is its own: a world left incomplete or from other settings is re-rendered.
    let cfg = SynthConfig {
        overwrite: true,
        ..cfg.clone()
    };
    synth::generate(gpu, &cfg, |_| {})
        .with_context(|| format!("generating the world in {}", cfg.out.display()))?;
    Ok(t.elapsed().as_secs_f64())
}

/// Sequences 00.. of the world: train, then validation, then test; the loop
/// world's sequences are separate. Every sequence has its own route and
/// street layout (drawn from its own seed), so no test route was trained on.
pub fn synthetic_split(
    gpu: &Gpu,
    dir: &Path,
    plan: &WorldPlan,
    net: &NetworkConfig,
) -> Result<DataSplit> {
    let root = dir.join("world");
    let mut cfg = SynthConfig::new(&root);
    cfg.sequences = plan.train_sequences + plan.val_sequences + plan.test_sequences;
    cfg.frames = Some(plan.frames);
    (cfg.width, cfg.height) = plan
        .render_size
        .unwrap_or((net.image_width as u32, net.image_height as u32));
    cfg.seed = plan.seed;
    let mut render_seconds = generate_world(gpu, &cfg)?;
    let all: Vec<String> = (0..cfg.sequences).map(synth::sequence_name).collect();
    let (train, rest) = all.split_at(plan.train_sequences);
    let (val, test) = rest.split_at(plan.val_sequences);

    // The same models on a world of another seed (as `uvo demo` scores its
    // model): the test sequences' count and length, routes drawn afresh.
    let unseen_root = dir.join("world-unseen");
    let mut ucfg = cfg.clone();
    ucfg.out = unseen_root.clone();
    ucfg.sequences = plan.test_sequences;
    ucfg.seed = unseen_world_seed(plan.seed);
    render_seconds += generate_world(gpu, &ucfg)?;

    let loop_root = dir.join("world-loops");
    let mut lcfg = cfg.clone();
    lcfg.out = loop_root.clone();
    lcfg.sequences = plan.loop_sequences;
    lcfg.frames = Some(plan.loop_frames);
    lcfg.seed = loop_world_seed(plan.seed);
    lcfg.loops = true;
    render_seconds += generate_world(gpu, &lcfg)?;
    Ok(DataSplit {
        source: "synthetic".into(),
        root,
        train: train.to_vec(),
        val: val.to_vec(),
        test: test.to_vec(),
        loop_root,
        loops: (0..plan.loop_sequences).map(synth::sequence_name).collect(),
        unseen: Some(UnseenWorld {
            root: unseen_root,
            sequences: (0..plan.test_sequences).map(synth::sequence_name).collect(),
            seed: ucfg.seed,
        }),
        resize: plan.render_size.is_some(),
        commands: vec![
            synth_command(&cfg),
            synth_command(&ucfg),
            synth_command(&lcfg),
        ],
        render_seconds,
    })
}
