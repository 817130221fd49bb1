//! Loop-candidate detection on images with SeqSLAM (Milford & Wyeth, ICRA
//! 2012): every frame becomes a patch-normalised thumbnail
//! ([`super::loop_detect_descriptor`]); the matrix of thumbnail differences
//! is contrast-enhanced over a neighbourhood of reference frames; a query
//! frame j matches the earlier frame i whose straight trail of `trail` frames
//! ending at (i, j), at any speed ratio in `[min_speed_ratio, max_speed_ratio]`,
//! has the lowest mean enhanced difference, provided the match is clearly
//! better than any other place (`min_margin`). Frames closer than
//! `exclusion` frames to the query are never candidates (temporal exclusion
//! of recent frames, which would always look alike).
//!
//! Why SeqSLAM and not a bag of binary words: the synthetic world and the
//! network run at thumbnail resolutions (tens of pixels high) where corner
//! features are too few to vote, while matching short image sequences stays
//! reliable there.

use super::loop_detect_descriptor::{describe, difference, Thumbnail, ThumbnailShape};

#[derive(Clone, Debug)]
pub struct LoopDetectorOptions {
    pub thumbnail: ThumbnailShape,
    /// Temporal exclusion: a candidate is at least this many frames older
    /// than the query.
    pub exclusion: usize,
    /// Frames in the matched trail (SeqSLAM's d_s).
    pub trail: usize,
    /// Half-width of the reference neighbourhood of the contrast enhancement.
    pub enhance_radius: usize,
    /// Speed ratios (reference frames per query frame) tried along a trail.
    pub min_speed_ratio: f32,
    pub max_speed_ratio: f32,
    pub speed_steps: usize,
    /// The best trail must beat the best one ending more than
    /// `uniqueness_radius` frames from it by this much (enhanced units).
    pub min_margin: f32,
    pub uniqueness_radius: usize,
}

impl Default for LoopDetectorOptions {
    fn default() -> Self {
        LoopDetectorOptions {
            thumbnail: ThumbnailShape::default(),
            exclusion: 300,
            trail: 30,
            enhance_radius: 60,
            min_speed_ratio: 0.6,
            max_speed_ratio: 1.6,
            speed_steps: 11,
            min_margin: 2.0,
            uniqueness_radius: 20,
        }
    }
}

/// A detected revisit: `query` looks like the earlier frame `matched`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopCandidate {
    pub query: usize,
    pub matched: usize,
    /// Mean enhanced difference along the best trail (lower is better).
    pub score: f32,
    /// How much worse the best trail elsewhere is.
    pub margin: f32,
}

/// Thumbnails of a whole sequence, one per frame.
pub fn describe_all(images: &[image::RgbImage], shape: ThumbnailShape) -> Vec<Thumbnail> {
    images.iter().map(|im| describe(im, shape)).collect()
}

/// Contrast-enhanced difference matrix, `d[j][i]` for i < j only (the rest
/// unused): each query column normalised to zero mean and unit deviation over
/// the reference neighbourhood of every entry.
fn enhanced_differences(thumbs: &[Thumbnail], radius: usize) -> Vec<Vec<f32>> {
    let n = thumbs.len();
    let mut out = Vec::with_capacity(n);
    for j in 0..n {
        let raw: Vec<f32> = (0..j).map(|i| difference(&thumbs[i], &thumbs[j])).collect();
        // Prefix sums make each neighbourhood's mean and variance O(1).
        let mut s = vec![0f64; j + 1];
        let mut s2 = vec![0f64; j + 1];
        for (k, &v) in raw.iter().enumerate() {
            s[k + 1] = s[k] + v as f64;
            s2[k + 1] = s2[k] + (v as f64).powi(2);
        }
        let col: Vec<f32> = (0..j)
            .map(|i| {
                let lo = i.saturating_sub(radius);
                let hi = (i + radius + 1).min(j);
                let m = (hi - lo) as f64;
                let mean = (s[hi] - s[lo]) / m;
                let var = ((s2[hi] - s2[lo]) / m - mean * mean).max(0.0);
                ((raw[i] as f64 - mean) / (var.sqrt() + 1e-6)) as f32
            })
            .collect();
        out.push(col);
    }
    out
}

/// Loop candidates of a sequence of thumbnails: at most one per query frame.
pub fn detect(thumbs: &[Thumbnail], opts: &LoopDetectorOptions) -> Vec<LoopCandidate> {
    let n = thumbs.len();
    let trail = opts.trail.max(1);
    let d = enhanced_differences(thumbs, opts.enhance_radius.max(1));
    let steps = opts.speed_steps.max(1);
    let speeds: Vec<f32> = (0..steps)
        .map(|s| {
            if steps == 1 {
                opts.min_speed_ratio
            } else {
                opts.min_speed_ratio
                    + (opts.max_speed_ratio - opts.min_speed_ratio) * s as f32 / (steps - 1) as f32
            }
        })
        .collect();
    let mut out = Vec::new();
    for j in (trail - 1)..n {
        if j < opts.exclusion {
            continue;
        }
        let last_ref = j - opts.exclusion;
        // Best trail score for every reference end frame i.
        let mut scores = vec![f32::INFINITY; last_ref + 1];
        for (i, slot) in scores.iter_mut().enumerate() {
            for &v in &speeds {
                let back = v * (trail - 1) as f32;
                if (i as f32) < back {
                    continue;
                }
                let mut sum = 0.0;
                for k in 0..trail {
                    let r = (i as f32 - v * k as f32).round() as usize;
                    sum += d[j - k][r];
                }
                *slot = slot.min(sum / trail as f32);
            }
        }
        let Some((best_i, &best)) = scores
            .iter()
            .enumerate()
            .filter(|(_, s)| s.is_finite())
            .min_by(|a, b| a.1.total_cmp(b.1))
        else {
            continue;
        };
        let other = scores
            .iter()
            .enumerate()
            .filter(|(i, s)| s.is_finite() && i.abs_diff(best_i) > opts.uniqueness_radius)
            .map(|(_, &s)| s)
            .fold(f32::INFINITY, f32::min);
        // With no other place to compare against there is no evidence of uniqueness.
        if !other.is_finite() {
            continue;
        }
        let margin = other - best;
        if margin >= opts.min_margin {
            out.push(LoopCandidate {
                query: j,
                matched: best_i,
                score: best,
                margin,
            });
        }
    }
    out
}
