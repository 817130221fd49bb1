//! A folder of camera frames: every PNG or JPEG file in it (`.png`,
//! `.jpg`, `.jpeg`, any case; other files are ignored), in the order of
//! their names (numerically when every name's stem is a number, so
//! `2.png` comes before `10.png`). All must have one size: each frame's
//! header is read before the run, and a frame of another size or one that
//! cannot be read is refused by name.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

pub struct FrameFolder {
    pub frames: Vec<PathBuf>,
    pub width: u32,
    pub height: u32,
}

fn is_frame(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| {
        ["png", "jpg", "jpeg"]
            .iter()
            .any(|x| e.eq_ignore_ascii_case(x))
    })
}

/// The frames of `dir`, checked for one readable size.
pub fn open(dir: &Path) -> Result<FrameFolder> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("--frames {}: cannot read the folder", dir.display()))?;
    let mut frames: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file() && is_frame(p))
        .collect();
    let stem_number = |p: &PathBuf| -> Option<u64> { p.file_stem()?.to_str()?.parse().ok() };
    if frames.iter().all(|p| stem_number(p).is_some()) {
        frames.sort_by_key(|p| (stem_number(p), p.clone()));
    } else {
        frames.sort();
    }
    if frames.len() < 2 {
        bail!(
            "--frames {}: {} PNG or JPEG frames found, odometry needs at least 2",
            dir.display(),
            frames.len()
        );
    }
    let (width, height) = dimensions(&frames[0])?;
    for f in &frames[1..] {
        let (w, h) = dimensions(f)?;
        if (w, h) != (width, height) {
            bail!(
                "{}: frame is {w}x{h}, but the sequence's frames are {width}x{height} (from {})",
                f.display(),
                frames[0].display()
            );
        }
    }
    Ok(FrameFolder {
        frames,
        width,
        height,
    })
}

fn dimensions(path: &Path) -> Result<(u32, u32)> {
    image::image_dimensions(path)
        .with_context(|| format!("{}: cannot read the frame's header", path.display()))
}

/// Decodes one frame as RGB8, checking its size against the sequence's.
pub fn load(path: &Path, width: u32, height: u32) -> Result<image::RgbImage> {
    let img = image::open(path)
        .with_context(|| format!("{}: cannot decode the frame", path.display()))?
        .to_rgb8();
    if img.dimensions() != (width, height) {
        bail!(
            "{}: frame is {}x{}, but the sequence's frames are {width}x{height}",
            path.display(),
            img.width(),
            img.height()
        );
    }
    Ok(img)
}
