//! The field of view the network was trained on, and the crop of another
//! camera's frames that shows it.
//!
//! Every network uvo trains sees KITTI's left colour camera: the renderer
//! draws its frames with KITTI 00's intrinsics scaled to the image size
//! (`Intrinsics::kitti_scaled`), and KITTI itself is that camera. So the
//! trained view is KITTI 00's window on the image plane z = 1, independent
//! of the network's input size: x from `(-0.5 - cx) / fx` to
//! `(W - 0.5 - cx) / fx`, y likewise (pixel centres at integer coordinates,
//! as in OpenCV and ROS `camera_info`; edges half a pixel out).
//!
//! The rule: a camera with intrinsics `(fx, fy, cx, cy)` shows that window
//! in columns `cx + fx x + 0.5` (left edge to right edge) and rows
//! `cy + fy y + 0.5`, rounded to whole pixels; the crop is resized (area
//! filter when shrinking, bilinear when growing) to the network's input,
//! as `uvo infer --resize` resizes. A camera whose frame misses more than
//! half a pixel of the window on any side cannot show what the network was
//! trained on, and is refused, naming both fields of view. Frames must be
//! rectified (no lens distortion is modelled).

use crate::data::calib::{Intrinsics, KITTI_CX, KITTI_CY, KITTI_FOCAL, KITTI_HEIGHT, KITTI_WIDTH};
use anyhow::{bail, Result};

/// A window on the normalised image plane (tangents of the angles; x to
/// the right, y down).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub left: f64,
    pub right: f64,
    pub top: f64,
    pub bottom: f64,
}

impl View {
    /// What a camera with intrinsics `k` sees in a `width` x `height` frame.
    pub fn of_camera(k: &Intrinsics, width: u32, height: u32) -> View {
        View {
            left: (-0.5 - k.cx) / k.fx,
            right: (width as f64 - 0.5 - k.cx) / k.fx,
            top: (-0.5 - k.cy) / k.fy,
            bottom: (height as f64 - 0.5 - k.cy) / k.fy,
        }
    }

    /// The view every uvo network was trained on (KITTI 00's left colour camera).
    pub fn trained() -> View {
        View::of_camera(
            &Intrinsics {
                fx: KITTI_FOCAL,
                fy: KITTI_FOCAL,
                cx: KITTI_CX,
                cy: KITTI_CY,
            },
            KITTI_WIDTH as u32,
            KITTI_HEIGHT as u32,
        )
    }

    /// Horizontal and vertical extent in degrees.
    pub fn degrees(&self) -> (f64, f64) {
        (
            (self.right.atan() - self.left.atan()).to_degrees(),
            (self.bottom.atan() - self.top.atan()).to_degrees(),
        )
    }

    /// `81.6 x 29.3 deg (x -40.2..41.4, y -14.4..14.9 deg)`.
    pub fn describe(&self) -> String {
        let (h, v) = self.degrees();
        let d = |t: f64| t.atan().to_degrees();
        format!(
            "{h:.1} x {v:.1} deg (x {:.1}..{:.1}, y {:.1}..{:.1} deg)",
            d(self.left),
            d(self.right),
            d(self.top),
            d(self.bottom)
        )
    }
}

/// Whole pixels of a frame: columns `x..x + width`, rows `y..y + height`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crop {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

/// The crop of a `width` x `height` frame of a camera with intrinsics `k`
/// that shows `view`; refused when the frame cannot cover it.
pub fn crop_for(k: &Intrinsics, width: u32, height: u32, view: &View) -> Result<Crop> {
    for (name, v) in [("fx", k.fx), ("fy", k.fy), ("cx", k.cx), ("cy", k.cy)] {
        if !v.is_finite() {
            bail!("intrinsics: {name} is not finite ({v})");
        }
    }
    if k.fx <= 0.0 || k.fy <= 0.0 {
        bail!(
            "intrinsics: focal lengths must be positive (fx {}, fy {})",
            k.fx,
            k.fy
        );
    }
    let x0 = (k.cx + k.fx * view.left + 0.5).round();
    let x1 = (k.cx + k.fx * view.right + 0.5).round();
    let y0 = (k.cy + k.fy * view.top + 0.5).round();
    let y1 = (k.cy + k.fy * view.bottom + 0.5).round();
    if x0 < 0.0 || y0 < 0.0 || x1 > width as f64 || y1 > height as f64 || x1 <= x0 || y1 <= y0 {
        bail!(
            "the camera's view cannot cover the network's: the camera (fx {}, fy {}, cx {}, cy {}, \
             {width}x{height}) sees {}, the network was trained on {}; the network's view would \
             need columns {x0}..{x1} and rows {y0}..{y1} of this {width}x{height} frame",
            k.fx,
            k.fy,
            k.cx,
            k.cy,
            View::of_camera(k, width, height).describe(),
            view.describe()
        );
    }
    Ok(Crop {
        x: x0 as u32,
        y: y0 as u32,
        width: (x1 - x0) as u32,
        height: (y1 - y0) as u32,
    })
}

/// The crop of an RGB frame, resized to the network's `width` x `height`.
pub fn crop_and_resize(
    frame: &image::RgbImage,
    crop: &Crop,
    width: u32,
    height: u32,
) -> image::RgbImage {
    let cropped = image::imageops::crop_imm(frame, crop.x, crop.y, crop.width, crop.height);
    crate::data::frames::resize_rgb(&cropped.to_image(), width, height)
}
