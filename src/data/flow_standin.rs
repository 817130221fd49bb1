//! STAND-IN for `data::flow` (ground-truth optical flow, written by the
//! renderer's `uvo synth --flow`, being added on another branch), with the
//! API that module will have, so that flow pretraining compiles and its tests
//! run before it lands. Delete this file, and point the `use ... as flow`
//! lines at `crate::data::flow`, when the real module is merged.
//!
//! Files: `ROOT/sequences/NN/flow/IIIIII.png`, the flow of frame i-1 to
//! frame i (i >= 1), KITTI `flow_occ` style: 16-bit RGB, `u = (R - 2^15) / 64`,
//! `v = (G - 2^15) / 64`, valid where `B > 0`.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// A dense flow field, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct FlowField {
    pub width: usize,
    pub height: usize,
    pub u: Vec<f32>,
    pub v: Vec<f32>,
    pub valid: Vec<bool>,
}

pub fn flow_path(root: &Path, sequence: &str, pair: usize) -> PathBuf {
    root.join("sequences").join(sequence).join("flow").join(format!("{pair:06}.png"))
}

pub fn read_flow_png(path: &Path) -> Result<FlowField> {
    let img = image::open(path).with_context(|| format!("{}: cannot read the flow image", path.display()))?;
    let img = match img {
        image::DynamicImage::ImageRgb16(i) => i,
        other => bail!("{}: a flow PNG must be 16-bit RGB, got {:?}", path.display(), other.color()),
    };
    let (width, height) = (img.width() as usize, img.height() as usize);
    let mut f = FlowField { width, height, u: Vec::with_capacity(width * height), v: Vec::with_capacity(width * height), valid: Vec::with_capacity(width * height) };
    for p in img.pixels() {
        f.u.push((p[0] as f32 - 32768.0) / 64.0);
        f.v.push((p[1] as f32 - 32768.0) / 64.0);
        f.valid.push(p[2] > 0);
    }
    Ok(f)
}

pub fn write_flow_png(path: &Path, f: &FlowField) -> Result<()> {
    let enc = |x: f32| (x * 64.0 + 32768.0).round().clamp(0.0, 65535.0) as u16;
    let mut img = image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::new(f.width as u32, f.height as u32);
    for (i, p) in img.pixels_mut().enumerate() {
        *p = image::Rgb([enc(f.u[i]), enc(f.v[i]), f.valid[i] as u16]);
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    img.save(path).with_context(|| format!("{}: cannot write the flow image", path.display()))
}

impl FlowField {
    /// Area average of the valid vectors over each target cell, the vectors
    /// scaled to the new size.
    pub fn resize(&self, width: usize, height: usize) -> FlowField {
        let (sx, sy) = (width as f32 / self.width as f32, height as f32 / self.height as f32);
        let mut out = FlowField { width, height, u: vec![0.0; width * height], v: vec![0.0; width * height], valid: vec![false; width * height] };
        for y in 0..height {
            let (y0, y1) = (y * self.height / height, ((y + 1) * self.height).div_ceil(height));
            for x in 0..width {
                let (x0, x1) = (x * self.width / width, ((x + 1) * self.width).div_ceil(width));
                let (mut su, mut sv, mut n) = (0.0, 0.0, 0);
                for yy in y0..y1 {
                    for xx in x0..x1 {
                        let i = yy * self.width + xx;
                        if self.valid[i] {
                            su += self.u[i];
                            sv += self.v[i];
                            n += 1;
                        }
                    }
                }
                if n > 0 {
                    let o = y * width + x;
                    out.u[o] = su / n as f32 * sx;
                    out.v[o] = sv / n as f32 * sy;
                    out.valid[o] = true;
                }
            }
        }
        out
    }
}

pub fn has_flow(root: &Path, sequence: &str) -> bool {
    flow_path(root, sequence, 1).is_file()
}
