//! Frames at the network's size: resizing and the FlowNetS normalisation.
//!
//! Resizing uses a triangle (bilinear) filter whose support widens with the
//! scale factor when shrinking, so downscaling averages the source area
//! (no aliasing) and upscaling is plain bilinear.
//!
//! Normalisation (what the encoder, shaped and initialised like FlowNetS,
//! expects): each channel is scaled to [0, 1] and FlowNetS's mean is
//! subtracted, `x = c / 255 - mean_c` with mean (R, G, B) = (0.45, 0.432,
//! 0.411), so inputs are centred near zero within about [-0.45, 0.59]
//! (a width-1 interval around 0, as in FlowNetS training). Layout of a
//! normalised frame: channels-first, `[3, H, W]`, RGB.

/// FlowNetS's per-channel mean of [0, 1]-scaled RGB.
pub const FLOWNET_MEAN: [f32; 3] = [0.45, 0.432, 0.411];

/// Resizes to `width` x `height` (a copy when the size already matches).
pub fn resize_rgb(img: &image::RgbImage, width: u32, height: u32) -> image::RgbImage {
    if img.width() == width && img.height() == height {
        return img.clone();
    }
    image::imageops::resize(img, width, height, image::imageops::FilterType::Triangle)
}

/// Normalises one RGB8 frame (row-major, interleaved) into `[3, H, W]`.
pub fn normalise_into(rgb: &[u8], out: &mut [f32]) {
    let pixels = rgb.len() / 3;
    assert_eq!(out.len(), pixels * 3, "output must hold 3 x H x W floats");
    for c in 0..3 {
        let plane = &mut out[c * pixels..(c + 1) * pixels];
        for (i, v) in plane.iter_mut().enumerate() {
            *v = rgb[i * 3 + c] as f32 / 255.0 - FLOWNET_MEAN[c];
        }
    }
}

/// Photometric jitter before normalisation: per-channel gain, contrast
/// about mid-grey and an additive brightness, in [0, 1] units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Photometric {
    pub gain: [f32; 3],
    pub contrast: f32,
    pub brightness: f32,
}

impl Photometric {
    pub const IDENTITY: Photometric = Photometric {
        gain: [1.0; 3],
        contrast: 1.0,
        brightness: 0.0,
    };
}

/// `normalise_into` with `jitter` applied, optionally mirrored left-right.
pub fn normalise_jittered_into(
    rgb: &[u8],
    width: usize,
    out: &mut [f32],
    jitter: &Photometric,
    mirror: bool,
) {
    let pixels = rgb.len() / 3;
    assert_eq!(out.len(), pixels * 3, "output must hold 3 x H x W floats");
    let identity = *jitter == Photometric::IDENTITY;
    for c in 0..3 {
        let plane = &mut out[c * pixels..(c + 1) * pixels];
        for (i, v) in plane.iter_mut().enumerate() {
            let src = if mirror {
                let (y, x) = (i / width, i % width);
                y * width + (width - 1 - x)
            } else {
                i
            };
            let mut x = rgb[src * 3 + c] as f32 / 255.0;
            // Without jitter, bit-identical to `normalise_into`.
            if !identity {
                x = ((x * jitter.gain[c] - 0.5) * jitter.contrast + 0.5 + jitter.brightness)
                    .clamp(0.0, 1.0);
            }
            *v = x - FLOWNET_MEAN[c];
        }
    }
}
