//! The image descriptor of SeqSLAM (Milford & Wyeth, "SeqSLAM: Visual
//! route-based navigation for sunny summer days and stormy winter nights",
//! ICRA 2012): a grey thumbnail, area-averaged down to a few hundred pixels,
//! then patch-normalised (every small patch to zero mean and unit variance) so
//! that exposure and contrast changes between two passes cancel out.

/// A patch-normalised grey thumbnail, row-major, `width * height` values.
#[derive(Clone, Debug)]
pub struct Thumbnail {
    pub width: usize,
    pub height: usize,
    pub values: Vec<f32>,
}

/// Thumbnail size and normalisation patch side (pixels of the thumbnail).
#[derive(Clone, Copy, Debug)]
pub struct ThumbnailShape {
    pub width: usize,
    pub height: usize,
    pub patch: usize,
}

impl Default for ThumbnailShape {
    fn default() -> Self {
        ThumbnailShape {
            width: 96,
            height: 32,
            patch: 8,
        }
    }
}

/// Grey level of an RGB pixel (Rec. 601 luma).
fn luma(p: &[u8]) -> f32 {
    0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32
}

/// Area average of the grey image into `shape`, then patch normalisation.
/// A thumbnail larger than the image is clamped to the image size.
pub fn describe(image: &image::RgbImage, shape: ThumbnailShape) -> Thumbnail {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let tw = shape.width.clamp(1, w.max(1));
    let th = shape.height.clamp(1, h.max(1));
    let mut sum = vec![0f32; tw * th];
    let mut count = vec![0f32; tw * th];
    let raw = image.as_raw();
    for y in 0..h {
        let ty = y * th / h;
        for x in 0..w {
            let tx = x * tw / w;
            sum[ty * tw + tx] += luma(&raw[3 * (y * w + x)..3 * (y * w + x) + 3]);
            count[ty * tw + tx] += 1.0;
        }
    }
    let mut values: Vec<f32> = sum
        .iter()
        .zip(&count)
        .map(|(s, c)| s / c.max(1.0))
        .collect();
    patch_normalise(&mut values, tw, th, shape.patch.max(1));
    Thumbnail {
        width: tw,
        height: th,
        values,
    }
}

/// Each `patch x patch` block (the last ones possibly smaller) to zero mean
/// and unit standard deviation; a flat block becomes all zeros.
fn patch_normalise(values: &mut [f32], width: usize, height: usize, patch: usize) {
    for by in (0..height).step_by(patch) {
        for bx in (0..width).step_by(patch) {
            let ys = by..(by + patch).min(height);
            let xs = bx..(bx + patch).min(width);
            let n = (ys.len() * xs.len()) as f32;
            let mut mean = 0.0;
            for y in ys.clone() {
                for x in xs.clone() {
                    mean += values[y * width + x];
                }
            }
            mean /= n;
            let mut var = 0.0;
            for y in ys.clone() {
                for x in xs.clone() {
                    var += (values[y * width + x] - mean).powi(2);
                }
            }
            let std = (var / n).sqrt();
            // Below one grey level of spread a block carries only noise.
            let scale = if std > 1.0 { 1.0 / std } else { 0.0 };
            for y in ys.clone() {
                for x in xs.clone() {
                    values[y * width + x] = (values[y * width + x] - mean) * scale;
                }
            }
        }
    }
}

/// Mean absolute difference of two thumbnails of one shape.
pub fn difference(a: &Thumbnail, b: &Thumbnail) -> f32 {
    let n = a.values.len().max(1) as f32;
    a.values
        .iter()
        .zip(&b.values)
        .map(|(x, y)| (x - y).abs())
        .sum::<f32>()
        / n
}
