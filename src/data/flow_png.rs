//! The KITTI `flow_occ` file: a 16-bit RGB PNG, per pixel
//! R = u * 64 + 2^15, G = v * 64 + 2^15 (rounded, clamped to 0..=65535, so
//! +-512 px in steps of 1/64 px), B = 1 where the vector is valid.
//! Invalid pixels are written as (0, 0, 0), as KITTI's development kit does;
//! the reader takes B = 0 as invalid whatever R and G hold, and any B > 0 as
//! valid (KITTI's reader does the same).

use super::flow::FlowField;
use crate::files::write_atomic;
use anyhow::{bail, Context, Result};
use image::ImageDecoder;
use std::path::Path;

/// Steps per pixel of the stored vectors.
pub const FLOW_SCALE: f64 = 64.0;
/// The stored value of a zero vector component.
pub const FLOW_OFFSET: f64 = 32768.0;

fn encode_component(x: f32) -> u16 {
    (x as f64 * FLOW_SCALE + FLOW_OFFSET)
        .round()
        .clamp(0.0, u16::MAX as f64) as u16
}

fn decode_component(w: u16) -> f32 {
    ((w as f64 - FLOW_OFFSET) / FLOW_SCALE) as f32
}

/// Writes `f` to `path` (temp file + rename: never a partial file).
pub fn write_flow_png(path: &Path, f: &FlowField) -> Result<()> {
    let n = f.width * f.height;
    if f.u.len() != n || f.v.len() != n || f.valid.len() != n {
        bail!(
            "{}: flow field of {}x{} has {} u, {} v and {} valid entries (need {n} each)",
            path.display(),
            f.width,
            f.height,
            f.u.len(),
            f.v.len(),
            f.valid.len()
        );
    }
    if n == 0 {
        bail!(
            "{}: cannot write an empty flow field ({}x{})",
            path.display(),
            f.width,
            f.height
        );
    }
    let (w, h) = (u32::try_from(f.width), u32::try_from(f.height));
    let (Ok(w), Ok(h)) = (w, h) else {
        bail!(
            "{}: flow field {}x{} too large for PNG",
            path.display(),
            f.width,
            f.height
        )
    };
    let mut words = Vec::with_capacity(n * 3);
    for i in 0..n {
        if f.valid[i] {
            if !f.u[i].is_finite() || !f.v[i].is_finite() {
                bail!(
                    "{}: pixel ({}, {}) is valid but its flow ({}, {}) is not finite",
                    path.display(),
                    i % f.width,
                    i / f.width,
                    f.u[i],
                    f.v[i]
                );
            }
            words.extend_from_slice(&[encode_component(f.u[i]), encode_component(f.v[i]), 1]);
        } else {
            words.extend_from_slice(&[0, 0, 0]);
        }
    }
    let mut bytes = Vec::new();
    use image::ImageEncoder;
    // Fixed settings: the same field gives the same bytes.
    image::codecs::png::PngEncoder::new_with_quality(
        &mut bytes,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(
        bytemuck::cast_slice(&words),
        w,
        h,
        image::ExtendedColorType::Rgb16,
    )
    .with_context(|| format!("{}: PNG encoding failed", path.display()))?;
    write_atomic(path, &bytes)
}

/// Reads a flow file; refuses anything but a 16-bit RGB PNG.
pub fn read_flow_png(path: &Path) -> Result<FlowField> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("{}: cannot open flow file", path.display()))?;
    let decoder = image::codecs::png::PngDecoder::new(std::io::BufReader::new(file))
        .with_context(|| format!("{}: not a readable PNG", path.display()))?;
    let colour = decoder.color_type();
    if colour != image::ColorType::Rgb16 {
        bail!(
            "{}: flow PNG must be 16-bit RGB (KITTI flow_occ), found {colour:?}",
            path.display()
        );
    }
    let (w, h) = decoder.dimensions();
    let (width, height) = (w as usize, h as usize);
    let mut bytes = vec![0u8; decoder.total_bytes() as usize];
    decoder.read_image(&mut bytes).with_context(|| {
        format!(
            "{}: cannot decode flow PNG (truncated or corrupt?)",
            path.display()
        )
    })?;
    // The decoder hands 16-bit samples over in native byte order.
    let words: Vec<u16> = bytes
        .chunks_exact(2)
        .map(|b| u16::from_ne_bytes([b[0], b[1]]))
        .collect();
    let mut f = FlowField::invalid(width, height);
    for (i, px) in words.chunks_exact(3).enumerate() {
        if px[2] != 0 {
            f.u[i] = decode_component(px[0]);
            f.v[i] = decode_component(px[1]);
            f.valid[i] = true;
        }
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("uvo-unit-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn round_trip_within_a_64th_of_a_pixel_and_exact_mask() {
        let dir = temp_dir("flow-png-roundtrip");
        let (w, h) = (13, 7);
        let n = w * h;
        let f = FlowField {
            width: w,
            height: h,
            u: (0..n).map(|i| (i as f32 * 0.731).sin() * 37.3).collect(),
            v: (0..n).map(|i| (i as f32 * 1.37).cos() * -12.9).collect(),
            valid: (0..n).map(|i| i % 5 != 2).collect(),
        };
        let path = dir.join("000001.png");
        write_flow_png(&path, &f).unwrap();
        let g = read_flow_png(&path).unwrap();
        assert_eq!((g.width, g.height), (w, h));
        assert_eq!(g.valid, f.valid);
        for i in 0..n {
            if f.valid[i] {
                assert!(
                    (g.u[i] - f.u[i]).abs() <= 0.5 / 64.0 + 1e-6
                        && (g.v[i] - f.v[i]).abs() <= 0.5 / 64.0 + 1e-6,
                    "pixel {i}"
                );
            } else {
                assert_eq!((g.u[i], g.v[i]), (0.0, 0.0));
            }
        }
        // Nothing left over from the atomic write.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_stored_words_follow_kitti() {
        assert_eq!(encode_component(0.0), 32768);
        assert_eq!(encode_component(1.0), 32768 + 64);
        assert_eq!(encode_component(-0.5), 32768 - 32);
        assert_eq!(encode_component(1e6), u16::MAX);
        assert_eq!(encode_component(-1e6), 0);
        assert_eq!(decode_component(32768 + 96), 1.5);
    }

    #[test]
    fn a_mismatched_or_non_finite_field_is_an_error_naming_the_file() {
        let dir = temp_dir("flow-png-bad-field");
        let path = dir.join("000002.png");
        let mut f = FlowField::invalid(3, 2);
        f.u.pop();
        assert!(format!("{:#}", write_flow_png(&path, &f).unwrap_err()).contains("000002.png"));
        let mut f = FlowField::invalid(3, 2);
        f.valid[4] = true;
        f.u[4] = f32::NAN;
        let e = format!("{:#}", write_flow_png(&path, &f).unwrap_err());
        assert!(e.contains("000002.png") && e.contains("(1, 1)"), "{e}");
        assert!(!path.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
