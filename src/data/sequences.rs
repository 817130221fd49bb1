//! Frames of a sequence at the network's input size, with the size check:
//! images of another size are an error unless resizing was asked for.

use crate::data::cache::{load_frames, CachePolicy, FrameStack};
use crate::data::kitti::{Camera, KittiSequence};
use crate::model::NetworkConfig;
use anyhow::{bail, Result};
use std::path::Path;

/// Checks that `root` exists and holds every named sequence.
pub fn check_sequences(root: &Path, names: &[String], flag: &str) -> Result<()> {
    if !root.is_dir() {
        bail!(
            "data folder {} does not exist (or is not a folder)",
            root.display()
        );
    }
    if names.is_empty() {
        bail!("{flag}: no sequences given");
    }
    let known = crate::data::kitti::list_sequences(root)?;
    for n in names {
        if !known.contains(n) {
            bail!(
                "{flag}: unknown sequence {n:?} in {} (it has: {})",
                root.display(),
                if known.is_empty() {
                    "none".to_string()
                } else {
                    known.join(", ")
                }
            );
        }
    }
    Ok(())
}

/// Opens a sequence and checks its image size against the network's.
pub fn open_sequence(
    root: &Path,
    name: &str,
    cfg: &NetworkConfig,
    resize: bool,
) -> Result<KittiSequence> {
    let seq = KittiSequence::open(root, name, Camera::LeftColour)?;
    if !resize && (seq.width as usize != cfg.image_width || seq.height as usize != cfg.image_height)
    {
        bail!(
            "sequence {name} in {}: images are {}x{} but the network takes {}x{} (pass --resize to scale them)",
            root.display(),
            seq.width,
            seq.height,
            cfg.image_width,
            cfg.image_height
        );
    }
    Ok(seq)
}

pub fn sequence_frames(seq: &KittiSequence, cfg: &NetworkConfig) -> Result<FrameStack> {
    load_frames(
        seq,
        cfg.image_width as u32,
        cfg.image_height as u32,
        &CachePolicy::Off,
    )
}

/// Splits "00,01" into names (trimmed, empty parts dropped).
pub fn parse_list(text: &str) -> Vec<String> {
    text.split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}
