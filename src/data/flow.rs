//! Dense optical flow of a frame pair: the field, where its file lives in a
//! KITTI-layout dataset, and resampling to another image size.
//!
//! `ROOT/sequences/NN/flow/IIIIII.png` holds the flow of pair i, from frame
//! i-1 to frame i (so there is no `000000.png`), in pixels of frame i-1 with
//! x right and y down, pixel centres at integer coordinates. The file format
//! (KITTI `flow_occ`, 16-bit RGB PNG) is in [`crate::data::flow_png`].

use std::path::{Path, PathBuf};

pub use super::flow_png::{read_flow_png, write_flow_png};

/// Flow vectors of one frame pair, row-major, `width * height` entries each.
/// `u`, `v` are meaningless (0) where `valid` is false.
#[derive(Clone, Debug, PartialEq)]
pub struct FlowField {
    pub width: usize,
    pub height: usize,
    pub u: Vec<f32>,
    pub v: Vec<f32>,
    pub valid: Vec<bool>,
}

/// Name of the flow folder next to `image_2`.
pub const FLOW_FOLDER: &str = "flow";

/// The file of pair `pair` (frame `pair - 1` to frame `pair`, so `pair >= 1`).
pub fn flow_path(root: &Path, sequence: &str, pair: usize) -> PathBuf {
    root.join("sequences")
        .join(sequence)
        .join(FLOW_FOLDER)
        .join(format!("{pair:06}.png"))
}

/// Whether sequence `sequence` has a flow file for every pair of its
/// `image_2` frames (a half-written folder, e.g. from an interrupted run,
/// does not count).
pub fn has_flow(root: &Path, sequence: &str) -> bool {
    let images = root.join("sequences").join(sequence).join("image_2");
    let Ok(entries) = std::fs::read_dir(&images) else {
        return false;
    };
    let frames = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().and_then(|x| x.to_str()) == Some("png"))
        .count();
    frames >= 2 && (1..frames).all(|pair| flow_path(root, sequence, pair).is_file())
}

impl FlowField {
    /// A field of `width x height` invalid vectors.
    pub fn invalid(width: usize, height: usize) -> FlowField {
        let n = width * height;
        FlowField {
            width,
            height,
            u: vec![0.0; n],
            v: vec![0.0; n],
            valid: vec![false; n],
        }
    }

    /// Share of valid vectors (0 for an empty field).
    pub fn valid_share(&self) -> f64 {
        if self.valid.is_empty() {
            return 0.0;
        }
        self.valid.iter().filter(|&&b| b).count() as f64 / self.valid.len() as f64
    }

    /// The field at another image size. Each target pixel covers a
    /// rectangle of source pixels (fractionally at its borders); its vector
    /// is the overlap-weighted mean of the VALID source vectors in it, scaled
    /// by the size ratio per axis (a displacement of u source pixels is
    /// u * width / self.width target pixels). A target pixel whose rectangle
    /// holds no valid source is invalid.
    pub fn resize(&self, width: usize, height: usize) -> FlowField {
        let mut out = FlowField::invalid(width, height);
        if self.width == 0 || self.height == 0 || width == 0 || height == 0 {
            return out;
        }
        let xs = overlaps(self.width, width);
        let ys = overlaps(self.height, height);
        let su = width as f64 / self.width as f64;
        let sv = height as f64 / self.height as f64;
        for (ty, yw) in ys.iter().enumerate() {
            for (tx, xw) in xs.iter().enumerate() {
                let (mut wsum, mut usum, mut vsum) = (0.0f64, 0.0f64, 0.0f64);
                for &(sy, wy) in yw {
                    for &(sx, wx) in xw {
                        let i = sy * self.width + sx;
                        if self.valid[i] {
                            let w = wx * wy;
                            wsum += w;
                            usum += w * self.u[i] as f64;
                            vsum += w * self.v[i] as f64;
                        }
                    }
                }
                if wsum > 0.0 {
                    let o = ty * width + tx;
                    out.u[o] = (usum / wsum * su) as f32;
                    out.v[o] = (vsum / wsum * sv) as f32;
                    out.valid[o] = true;
                }
            }
        }
        out
    }
}

/// For each of `target` cells along an axis of `source` cells: the source
/// cells it overlaps and by how much (in source cells), both axes spanning
/// the same extent.
fn overlaps(source: usize, target: usize) -> Vec<Vec<(usize, f64)>> {
    let scale = source as f64 / target as f64;
    (0..target)
        .map(|t| {
            let (a, b) = (t as f64 * scale, (t + 1) as f64 * scale);
            let first = a.floor() as usize;
            let last = (b.ceil() as usize).min(source);
            (first..last)
                .filter_map(|s| {
                    let w = (b.min((s + 1) as f64) - a.max(s as f64)).max(0.0);
                    (w > 1e-12).then_some((s, w))
                })
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(width: usize, height: usize, cells: &[(f32, f32, bool)]) -> FlowField {
        FlowField {
            width,
            height,
            u: cells.iter().map(|c| c.0).collect(),
            v: cells.iter().map(|c| c.1).collect(),
            valid: cells.iter().map(|c| c.2).collect(),
        }
    }

    #[test]
    fn halving_averages_only_valid_vectors_and_scales_them() {
        // 4x2 -> 2x1: each target pixel covers a 2x2 block.
        let f = field(
            4,
            2,
            &[
                (4.0, 2.0, true),
                (8.0, -2.0, true),
                (1.0, 1.0, false),
                (1.0, 1.0, false),
                (6.0, 0.0, true),
                (100.0, 100.0, false),
                (1.0, 1.0, false),
                (1.0, 1.0, false),
            ],
        );
        let r = f.resize(2, 1);
        // Left block: valid (4,2), (8,-2), (6,0) -> mean (6, 0); x halves, y halves.
        assert_eq!(r.valid, vec![true, false]);
        assert!(
            (r.u[0] - 3.0).abs() < 1e-6 && (r.v[0] - 0.0).abs() < 1e-6,
            "{:?}",
            r
        );
        assert_eq!((r.u[1], r.v[1]), (0.0, 0.0));
    }

    #[test]
    fn fractional_overlaps_weigh_by_area() {
        // 3x1 -> 2x1: target 0 covers source [0, 1.5), target 1 covers [1.5, 3).
        let f = field(
            3,
            1,
            &[(3.0, 6.0, true), (9.0, 0.0, true), (0.0, 3.0, false)],
        );
        let r = f.resize(2, 1);
        // Target 0: (1 * 3 + 0.5 * 9) / 1.5 = 5, scaled by 2/3 -> 10/3; v: 6/1.5 = 4 (y scale 1).
        assert!(
            (r.u[0] - 10.0 / 3.0).abs() < 1e-5 && (r.v[0] - 4.0).abs() < 1e-5,
            "{:?}",
            r
        );
        // Target 1: only the half of source 1 is valid -> (9, 0) * (2/3, 1).
        assert!(
            r.valid[1] && (r.u[1] - 6.0).abs() < 1e-5 && r.v[1].abs() < 1e-6,
            "{:?}",
            r
        );
    }

    #[test]
    fn upsampling_copies_and_scales() {
        let f = field(2, 1, &[(1.0, 1.0, true), (0.0, 0.0, false)]);
        let r = f.resize(4, 2);
        assert_eq!(
            r.valid,
            vec![true, true, false, false, true, true, false, false]
        );
        assert!(r
            .u
            .iter()
            .zip(&r.valid)
            .all(|(&u, &ok)| !ok || (u - 2.0).abs() < 1e-6));
        assert!(r
            .v
            .iter()
            .zip(&r.valid)
            .all(|(&v, &ok)| !ok || (v - 2.0).abs() < 1e-6));
        assert_eq!(f.resize(0, 3).u.len(), 0);
    }

    #[test]
    fn flow_file_of_pair_one_is_000001() {
        let p = flow_path(Path::new("/data"), "03", 1);
        assert_eq!(p, Path::new("/data/sequences/03/flow/000001.png"));
    }
}
