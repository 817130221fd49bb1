//! The preprocessing cache: one binary file per sequence, camera and size
//! holding every frame resized to the network size (RGB8), so PNGs are
//! decoded once. The header carries a fingerprint of the source images
//! (names, sizes, modification times) and the size; any change rebuilds it.
//!
//! File: `<cache dir>/<image_N>_<W>x<H>.frames`, by default the cache dir
//! is `ROOT/sequences/NN/uvo_cache/`. Layout: magic `UVOFRM01`, then u32 LE
//! width, height, frames, reserved, u64 LE fingerprint, then frames x H x W
//! x 3 bytes.

use super::frames::resize_rgb;
use super::kitti::KittiSequence;
use crate::files::write_atomic;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"UVOFRM01";
const HEADER: usize = 32;
/// Bumped when resizing changes, so old caches are rebuilt.
const RESIZE_VERSION: u64 = 1;

/// Every frame of a sequence at one size, RGB8 interleaved, frame after frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameStack {
    pub width: u32,
    pub height: u32,
    pub frames: usize,
    pub rgb: Vec<u8>,
}

impl FrameStack {
    pub fn frame_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }
    pub fn frame(&self, i: usize) -> &[u8] {
        let n = self.frame_bytes();
        &self.rgb[i * n..(i + 1) * n]
    }
}

/// Where frames are cached.
#[derive(Clone, Debug, PartialEq)]
pub enum CachePolicy {
    /// `ROOT/sequences/NN/uvo_cache/`.
    InSequence,
    /// A folder of its own (one file per sequence name, camera and size).
    Dir(PathBuf),
    /// Decode every time.
    Off,
}

pub(crate) fn fnv(h: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *h ^= *b as u64;
        *h = h.wrapping_mul(0x100000001b3);
    }
}

/// Fingerprint of the source images and the target size.
pub fn fingerprint(seq: &KittiSequence, width: u32, height: u32) -> Result<u64> {
    let mut h = 0xcbf29ce484222325u64;
    fnv(&mut h, &RESIZE_VERSION.to_le_bytes());
    fnv(&mut h, &width.to_le_bytes());
    fnv(&mut h, &height.to_le_bytes());
    for p in &seq.images {
        let meta =
            std::fs::metadata(p).with_context(|| format!("{}: cannot stat image", p.display()))?;
        fnv(
            &mut h,
            p.file_name()
                .map(|n| n.as_encoded_bytes())
                .unwrap_or_default(),
        );
        fnv(&mut h, &meta.len().to_le_bytes());
        if let Ok(m) = meta.modified() {
            if let Ok(d) = m.duration_since(std::time::UNIX_EPOCH) {
                fnv(&mut h, &d.as_nanos().to_le_bytes());
            }
        }
    }
    Ok(h)
}

pub fn cache_path(
    seq: &KittiSequence,
    policy: &CachePolicy,
    width: u32,
    height: u32,
) -> Option<PathBuf> {
    let file = format!("{}_{width}x{height}.frames", seq.camera.folder());
    match policy {
        CachePolicy::InSequence => Some(
            super::kitti::sequence_dir(&seq.root, &seq.name)
                .join("uvo_cache")
                .join(file),
        ),
        CachePolicy::Dir(d) => Some(d.join(format!("{}_{file}", seq.name))),
        CachePolicy::Off => None,
    }
}

fn read_cache(
    path: &Path,
    width: u32,
    height: u32,
    frames: usize,
    print: u64,
) -> Option<FrameStack> {
    let bytes = std::fs::read(path).ok()?;
    if bytes.len() < HEADER || &bytes[..8] != MAGIC {
        return None;
    }
    let word =
        |i: usize| u32::from_le_bytes(bytes[8 + 4 * i..12 + 4 * i].try_into().expect("4 bytes"));
    let stored_print = u64::from_le_bytes(bytes[24..32].try_into().expect("8 bytes"));
    let (w, h, n) = (word(0), word(1), word(2) as usize);
    let body = w as usize * h as usize * 3 * n;
    if w != width
        || h != height
        || n != frames
        || stored_print != print
        || bytes.len() != HEADER + body
    {
        return None;
    }
    Some(FrameStack {
        width,
        height,
        frames,
        rgb: bytes[HEADER..].to_vec(),
    })
}

fn decode_all(seq: &KittiSequence, width: u32, height: u32) -> Result<FrameStack> {
    let n = seq.len();
    let frame_bytes = width as usize * height as usize * 3;
    let mut rgb = vec![0u8; n * frame_bytes];
    // PNG decoding dominates: split the frames over the available cores.
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .clamp(1, 8);
    let per = n.div_ceil(workers).max(1);
    std::thread::scope(|scope| -> Result<()> {
        let handles: Vec<_> = rgb
            .chunks_mut(per * frame_bytes)
            .enumerate()
            .map(|(c, chunk)| {
                scope.spawn(move || -> Result<()> {
                    for (k, out) in chunk.chunks_mut(frame_bytes).enumerate() {
                        let img = seq.read_rgb(c * per + k)?;
                        out.copy_from_slice(resize_rgb(&img, width, height).as_raw());
                    }
                    Ok(())
                })
            })
            .collect();
        for h in handles {
            h.join()
                .map_err(|_| anyhow::anyhow!("image decoder thread panicked"))??;
        }
        Ok(())
    })?;
    Ok(FrameStack {
        width,
        height,
        frames: n,
        rgb,
    })
}

/// Every frame of `seq` at `width` x `height`, from the cache when it is
/// current, else decoded (and the cache rewritten).
pub fn load_frames(
    seq: &KittiSequence,
    width: u32,
    height: u32,
    policy: &CachePolicy,
) -> Result<FrameStack> {
    if width == 0 || height == 0 {
        bail!("network image size must be positive, got {width}x{height}");
    }
    let Some(path) = cache_path(seq, policy, width, height) else {
        return decode_all(seq, width, height);
    };
    let print = fingerprint(seq, width, height)?;
    if let Some(stack) = read_cache(&path, width, height, seq.len(), print) {
        return Ok(stack);
    }
    let stack = decode_all(seq, width, height)?;
    let mut bytes = Vec::with_capacity(HEADER + stack.rgb.len());
    bytes.extend_from_slice(MAGIC);
    for v in [width, height, stack.frames as u32, 0] {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    bytes.extend_from_slice(&print.to_le_bytes());
    bytes.extend_from_slice(&stack.rgb);
    let written = path
        .parent()
        .map(|d| {
            std::fs::create_dir_all(d)
                .with_context(|| format!("{}: cannot create cache folder", d.display()))
        })
        .unwrap_or(Ok(()))
        .and_then(|_| write_atomic(&path, &bytes));
    if let Err(e) = written {
        // A read-only dataset still works, only slower next time.
        eprintln!(
            "uvo: warning: frame cache not written ({e:#}); frames will be decoded again next run"
        );
    }
    Ok(stack)
}
