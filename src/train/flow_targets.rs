//! Host-side flow arithmetic of flow pretraining: the per-scale targets
//! (area average of the valid vectors of the full-resolution flow over each
//! cell, as FlowNetS's `adaptive_avg_pool2d` of the target but skipping
//! invalid pixels), left-right mirroring, the bilinear upsampling of flow2
//! back to full resolution (PyTorch's `interpolate(mode="bilinear",
//! align_corners=False)`), and the endpoint error of a full-resolution
//! prediction.
//!
//! Units: the targets keep the vectors in input pixels at every scale and
//! divide them by `DIV_FLOW`, as FlowNetS trains (it pools the target
//! without rescaling it); the predictions are in those units too.

use crate::data::flow::FlowField;
use crate::model::flow_decoder::DIV_FLOW;

/// The cells of `[0, full)` pooled into cell `i` of `cells`:
/// `floor(i * full / cells) .. ceil((i + 1) * full / cells)`.
fn bin(i: usize, cells: usize, full: usize) -> std::ops::Range<usize> {
    (i * full / cells)..((i + 1) * full).div_ceil(cells)
}

/// Target of one item at `h x w`: `[2, h, w]` (u then v, in DIV_FLOW units)
/// and which cells hold at least one valid vector.
pub fn area_target(f: &FlowField, h: usize, w: usize) -> (Vec<f32>, Vec<bool>) {
    let mut uv = vec![0f32; 2 * h * w];
    let mut valid = vec![false; h * w];
    for y in 0..h {
        for x in 0..w {
            let (mut su, mut sv, mut n) = (0f64, 0f64, 0usize);
            for yy in bin(y, h, f.height) {
                for xx in bin(x, w, f.width) {
                    let i = yy * f.width + xx;
                    if f.valid[i] {
                        su += f.u[i] as f64;
                        sv += f.v[i] as f64;
                        n += 1;
                    }
                }
            }
            if n > 0 {
                let o = y * w + x;
                uv[o] = (su / n as f64 / DIV_FLOW as f64) as f32;
                uv[h * w + o] = (sv / n as f64 / DIV_FLOW as f64) as f32;
                valid[o] = true;
            }
        }
    }
    (uv, valid)
}

/// The flow of the left-right mirrored frame pair: columns reversed, u negated.
pub fn mirror(f: &FlowField) -> FlowField {
    let mut out = f.clone();
    for y in 0..f.height {
        for x in 0..f.width {
            let (o, i) = (y * f.width + x, y * f.width + (f.width - 1 - x));
            out.u[o] = -f.u[i];
            out.v[o] = f.v[i];
            out.valid[o] = f.valid[i];
        }
    }
    out
}

/// Bilinear resampling of `channels` planes `h x w` to `out_h x out_w`
/// (half-pixel centres, edges clamped: PyTorch's `align_corners=False`).
pub fn upsample_bilinear(
    src: &[f32],
    channels: usize,
    h: usize,
    w: usize,
    out_h: usize,
    out_w: usize,
) -> Vec<f32> {
    let taps = |o: usize, out: usize, inp: usize| {
        let s = ((o as f64 + 0.5) * inp as f64 / out as f64 - 0.5).max(0.0);
        let i0 = (s.floor() as usize).min(inp - 1);
        let i1 = (i0 + 1).min(inp - 1);
        (i0, i1, s - i0 as f64)
    };
    let rows: Vec<_> = (0..out_h).map(|y| taps(y, out_h, h)).collect();
    let cols: Vec<_> = (0..out_w).map(|x| taps(x, out_w, w)).collect();
    let mut out = vec![0f32; channels * out_h * out_w];
    for c in 0..channels {
        let p = &src[c * h * w..(c + 1) * h * w];
        for (y, &(y0, y1, fy)) in rows.iter().enumerate() {
            for (x, &(x0, x1, fx)) in cols.iter().enumerate() {
                let top = p[y0 * w + x0] as f64 * (1.0 - fx) + p[y0 * w + x1] as f64 * fx;
                let bottom = p[y1 * w + x0] as f64 * (1.0 - fx) + p[y1 * w + x1] as f64 * fx;
                out[(c * out_h + y) * out_w + x] = (top * (1.0 - fy) + bottom * fy) as f32;
            }
        }
    }
    out
}

/// Sums of the endpoint error of `pred` (`[2, H, W]`, input pixels) and of
/// the zero flow over the valid pixels of `gt`, and their count.
pub fn epe_sums(pred: &[f32], gt: &FlowField) -> (f64, f64, usize) {
    let plane = gt.width * gt.height;
    let (mut model, mut zero, mut n) = (0.0, 0.0, 0);
    for i in (0..plane).filter(|&i| gt.valid[i]) {
        let (u, v) = (gt.u[i] as f64, gt.v[i] as f64);
        model += ((pred[i] as f64 - u).powi(2) + (pred[plane + i] as f64 - v).powi(2)).sqrt();
        zero += (u * u + v * v).sqrt();
        n += 1;
    }
    (model, zero, n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(w: usize, h: usize, f: impl Fn(usize, usize) -> (f32, f32, bool)) -> FlowField {
        let mut out = FlowField {
            width: w,
            height: h,
            u: vec![],
            v: vec![],
            valid: vec![],
        };
        for y in 0..h {
            for x in 0..w {
                let (u, v, ok) = f(x, y);
                out.u.push(u);
                out.v.push(v);
                out.valid.push(ok);
            }
        }
        out
    }

    #[test]
    fn area_target_averages_only_valid_vectors_and_keeps_pixel_units() {
        // 4x2 -> 2x1: cells of 2x2; in the right cell only x = 3 is valid.
        let f = field(4, 2, |x, y| {
            (x as f32 * 20.0, 40.0, x < 2 || (x == 3 && y == 0))
        });
        let (uv, valid) = area_target(&f, 1, 2);
        assert_eq!(valid, vec![true, true]);
        assert_eq!(uv, vec![0.5, 3.0, 2.0, 2.0]);
        let none = field(3, 3, |_, _| (1.0, 1.0, false));
        assert_eq!(area_target(&none, 2, 2).1, vec![false; 4]);
        // Odd sizes: bins overlap but cover everything.
        let g = field(5, 3, |_, _| (10.0, -20.0, true));
        let (uv, valid) = area_target(&g, 2, 3);
        assert!(valid.iter().all(|&v| v));
        assert!(
            uv[..6].iter().all(|&u| (u - 0.5).abs() < 1e-7)
                && uv[6..].iter().all(|&v| (v + 1.0).abs() < 1e-7)
        );
    }

    #[test]
    fn mirroring_twice_is_the_identity_and_negates_u() {
        let f = field(5, 2, |x, y| (x as f32 + 1.0, y as f32, x != 1));
        let m = mirror(&f);
        assert_eq!((m.u[0], m.v[0], m.valid[3]), (-5.0, 0.0, false));
        assert_eq!(mirror(&m), f);
    }

    #[test]
    fn bilinear_upsampling_is_pytorchs_align_corners_false() {
        // [0, 1] on 2 pixels to 4: sources at -0.25 (clamped), 0.25, 0.75, 1.25 (clamped).
        let up = upsample_bilinear(&[0.0, 1.0], 1, 1, 2, 1, 4);
        assert_eq!(up, vec![0.0, 0.25, 0.75, 1.0]);
        let c = upsample_bilinear(&[3.0; 2 * 6], 2, 2, 3, 8, 12);
        assert!(c.iter().all(|&v| v == 3.0));
    }
}
