//! A KITTI-format world whose flow is known exactly: each sequence is a
//! smooth random texture translated by a constant whole-pixel step per frame,
//! with its flow files (the step everywhere, valid where the pixel stays in
//! the next frame) written by the flow module.

#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use uvo::data::flow::{flow_path, write_flow_png, FlowField};

pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uvo-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A texture of blurred random colours (features a few pixels wide).
fn texture(w: usize, h: usize, rng: &mut ChaCha8Rng) -> Vec<[f32; 3]> {
    let mut t: Vec<[f32; 3]> = (0..w * h)
        .map(|_| {
            [
                rng.random::<f32>(),
                rng.random::<f32>(),
                rng.random::<f32>(),
            ]
        })
        .collect();
    for _ in 0..2 {
        let src = t.clone();
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0f32; 3];
                let mut n = 0.0;
                for (dy, dx) in [(0i64, 0i64), (0, 1), (1, 0), (0, -1), (-1, 0)] {
                    let (yy, xx) = (y as i64 + dy, x as i64 + dx);
                    if yy >= 0 && xx >= 0 && (yy as usize) < h && (xx as usize) < w {
                        let p = src[yy as usize * w + xx as usize];
                        (0..3).for_each(|c| acc[c] += p[c]);
                        n += 1.0;
                    }
                }
                t[y * w + x] = acc.map(|a| a / n);
            }
        }
    }
    // Stretch the contrast back after blurring.
    t.iter()
        .map(|p| p.map(|v| ((v - 0.5) * 2.5 + 0.5).clamp(0.0, 1.0)))
        .collect()
}

/// Sequence `name` of `frames` frames `width x height`, the content moving
/// by `(dx, dy)` pixels per frame, with its flow files.
pub fn translating_sequence(
    root: &Path,
    name: &str,
    frames: usize,
    width: usize,
    height: usize,
    step: (i64, i64),
    seed: u64,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let margin = (frames as i64) * step.0.abs().max(step.1.abs()) + 2;
    let (tw, th) = (width + 2 * margin as usize, height + 2 * margin as usize);
    let tex = texture(tw, th, &mut rng);
    let dir = root.join("sequences").join(name).join("image_2");
    std::fs::create_dir_all(&dir).unwrap();
    for k in 0..frames as i64 {
        let mut img = image::RgbImage::new(width as u32, height as u32);
        for (x, y, p) in img.enumerate_pixels_mut() {
            // frame_k(x, y) = frame_{k-1}(x - dx, y - dy)
            let tx = (x as i64 - k * step.0 + margin) as usize;
            let ty = (y as i64 - k * step.1 + margin) as usize;
            *p = image::Rgb(tex[ty * tw + tx].map(|v| (v * 255.0).round() as u8));
        }
        img.save(dir.join(format!("{k:06}.png"))).unwrap();
    }
    for pair in 1..frames {
        let mut f = FlowField {
            width,
            height,
            u: vec![],
            v: vec![],
            valid: vec![],
        };
        for y in 0..height as i64 {
            for x in 0..width as i64 {
                f.u.push(step.0 as f32);
                f.v.push(step.1 as f32);
                let (nx, ny) = (x + step.0, y + step.1);
                f.valid
                    .push(nx >= 0 && ny >= 0 && nx < width as i64 && ny < height as i64);
            }
        }
        let path = flow_path(root, name, pair);
        std::fs::create_dir_all(path.parent().expect("a flow folder")).unwrap();
        write_flow_png(&path, &f).unwrap();
    }
}
