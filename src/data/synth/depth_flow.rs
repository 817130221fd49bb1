//! Ground-truth optical flow of a rendered frame pair from the renderer's
//! two depth maps and the cameras' relative pose, on the CPU in f64 (a few
//! dozen flops a pixel: no kernel needed).
//!
//! A pixel (x, y) of frame a with depth z is the camera-a point
//! z ((x - cx) / fx, (y - cy) / fy, 1), moved into camera b and projected:
//! (u, v) = (x', y') - (x, y), pixel centres at integer coordinates as in
//! the renderer. The vector is invalid where frame a sees sky, where the
//! point lands behind camera b or outside frame b, and where frame b sees
//! another surface there (occlusion).
//!
//! The occlusion test compares the point's depth in camera b with frame b's
//! depth at the landing position, relative tolerance [`DEPTH_TOLERANCE`]:
//! first interpolated bilinearly in INVERSE depth between the four pixels
//! around it (exact on any plane, since inverse depth is affine in the
//! pixel coordinates there), then, where that fails (a depth edge among the
//! four, or sky), against the nearest pixel alone. A landing depth too far
//! counts as a mismatch as well as one too near: it means frame b's ray
//! missed the surface (a pole thinner than a pixel), so nothing there
//! confirms the point is seen.

use super::super::flow::FlowField;
use crate::data::calib::Intrinsics;
use crate::lie::Pose;
use nalgebra::Vector3;

/// Relative depth mismatch still taken as the same surface. The world's
/// surfaces are quantised (ground heights in 4 mm steps, 1.65 m below the
/// camera: 0.25 % of a ground point's depth) and the depths are f32; 3 %
/// leaves room for those and for interpolating across the grid's wall
/// staircases, while a kerb (10+ cm at a few metres), a car, a pole or a
/// wall in front of what lies behind differs by more.
pub const DEPTH_TOLERANCE: f64 = 0.03;

/// Points closer than this to camera b's image plane count as behind it.
pub const NEAR_PLANE: f64 = 1e-3;

/// The rigid motion taking camera-a coordinates to camera-b coordinates, for
/// a camera `offset_x` metres along camera 0's x axis (image_2: -0.06), from
/// the KITTI poses of camera 0 at frames a and b.
pub fn camera_b_from_a(pose_a: &Pose, pose_b: &Pose, offset_x: f64) -> Pose {
    let offset = Pose::new(
        nalgebra::Matrix3::identity(),
        Vector3::new(offset_x, 0.0, 0.0),
    );
    // Camera k's pose is P_k * offset; b_from_a = (P_b offset)^-1 (P_a offset).
    (offset.inverse() * pose_b.inverse()) * (*pose_a * offset)
}

/// Frame b's depth at (xb, yb) by bilinear interpolation of inverse depth;
/// None unless all four pixels around it hit a surface.
fn inverse_depth_bilinear(
    depth: &[f32],
    width: usize,
    height: usize,
    xb: f64,
    yb: f64,
) -> Option<f64> {
    let x0 = xb.floor().clamp(0.0, (width - 1) as f64) as usize;
    let y0 = yb.floor().clamp(0.0, (height - 1) as f64) as usize;
    let x1 = (x0 + 1).min(width - 1);
    let y1 = (y0 + 1).min(height - 1);
    let fx = (xb - x0 as f64).clamp(0.0, 1.0);
    let fy = (yb - y0 as f64).clamp(0.0, 1.0);
    let inv = |x: usize, y: usize| {
        let d = depth[y * width + x] as f64;
        (d > 0.0 && d.is_finite()).then(|| 1.0 / d)
    };
    let (a, b, c, d) = (inv(x0, y0)?, inv(x1, y0)?, inv(x0, y1)?, inv(x1, y1)?);
    Some((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy)
}

fn same_depth(projected: f64, seen: f64) -> bool {
    seen > 0.0 && seen.is_finite() && (projected / seen - 1.0).abs() <= DEPTH_TOLERANCE
}

/// Whether frame b sees the point of depth `z` (camera b) at (xb, yb).
fn visible_in_b(depth: &[f32], width: usize, height: usize, xb: f64, yb: f64, z: f64) -> bool {
    if let Some(inv) = inverse_depth_bilinear(depth, width, height, xb, yb) {
        if (z * inv - 1.0).abs() <= DEPTH_TOLERANCE {
            return true;
        }
    }
    let nx = (xb.round().max(0.0) as usize).min(width - 1);
    let ny = (yb.round().max(0.0) as usize).min(height - 1);
    same_depth(z, depth[ny * width + nx] as f64)
}

/// The flow from frame a to frame b (row-major depth maps of `width x
/// height`, depth <= 0 or non-finite = no hit), `b_from_a` as from
/// [`camera_b_from_a`]. Depth maps of the wrong length give an all-invalid
/// field.
pub fn flow_from_depth(
    depth_a: &[f32],
    depth_b: &[f32],
    width: usize,
    height: usize,
    k: &Intrinsics,
    b_from_a: &Pose,
) -> FlowField {
    let mut f = FlowField::invalid(width, height);
    let n = width * height;
    if n == 0 || depth_a.len() != n || depth_b.len() != n {
        return f;
    }
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let z = depth_a[i] as f64;
            if !(z > 0.0 && z.is_finite()) {
                continue;
            }
            let pa = Vector3::new(
                (x as f64 - k.cx) / k.fx * z,
                (y as f64 - k.cy) / k.fy * z,
                z,
            );
            let pb = b_from_a.transform_point(&pa);
            if pb.z <= NEAR_PLANE {
                continue;
            }
            let xb = k.fx * pb.x / pb.z + k.cx;
            let yb = k.fy * pb.y / pb.z + k.cy;
            // Pixel (x, y) covers [x - 0.5, x + 0.5): the image spans [-0.5, w - 0.5).
            if !(xb >= -0.5 && xb < width as f64 - 0.5 && yb >= -0.5 && yb < height as f64 - 0.5) {
                continue;
            }
            if !visible_in_b(depth_b, width, height, xb, yb, pb.z) {
                continue;
            }
            f.u[i] = (xb - x as f64) as f32;
            f.v[i] = (yb - y as f64) as f32;
            f.valid[i] = true;
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: Intrinsics = Intrinsics {
        fx: 50.0,
        fy: 40.0,
        cx: 15.5,
        cy: 9.0,
    };
    const W: usize = 32;
    const H: usize = 20;

    /// Depth of a fronto-parallel wall at `z` with a square of `near` in front.
    fn wall(z: f32, near: Option<(usize, usize, usize, f32)>) -> Vec<f32> {
        let mut d = vec![z; W * H];
        if let Some((x0, y0, s, zn)) = near {
            for y in y0..y0 + s {
                for x in x0..x0 + s {
                    d[y * W + x] = zn;
                }
            }
        }
        d
    }

    #[test]
    fn sideways_motion_in_front_of_a_wall_is_a_uniform_shift() {
        // Camera b 0.2 m to the right: points move 0.2 m left, u = -fx 0.2 / z.
        let b_from_a = Pose::new(nalgebra::Matrix3::identity(), Vector3::new(-0.2, 0.0, 0.0));
        let d = wall(5.0, None);
        let f = flow_from_depth(&d, &d, W, H, &K, &b_from_a);
        let shift = -50.0 * 0.2 / 5.0;
        for y in 0..H {
            for x in 0..W {
                let i = y * W + x;
                // Landing left of -0.5 only for the first two columns.
                assert_eq!(f.valid[i], x as f64 + shift >= -0.5, "({x}, {y})");
                if f.valid[i] {
                    assert!((f.u[i] as f64 - shift).abs() < 1e-9 && f.v[i] == 0.0);
                }
            }
        }
    }

    #[test]
    fn occluded_sky_and_behind_are_invalid() {
        let b_from_a = Pose::new(nalgebra::Matrix3::identity(), Vector3::new(-0.2, 0.0, 0.0));
        let mut a = wall(5.0, None);
        a[3 * W + 20] = 0.0; // sky in frame a
                             // In frame b a box at 2 m covers x 10..16, y 5..11: the wall behind is hidden there.
        let b = wall(5.0, Some((10, 5, 6, 2.0)));
        let f = flow_from_depth(&a, &b, W, H, &K, &b_from_a);
        assert!(!f.valid[3 * W + 20]);
        // Wall pixel (14, 8) lands at (12, 8), inside the box: occluded.
        assert!(!f.valid[8 * W + 14]);
        // Pixel (20, 8) lands at (18, 8), clear of the box: seen.
        assert!(f.valid[8 * W + 20]);
        // Everything behind camera b.
        let behind = Pose::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, 0.0, -6.0));
        assert!(flow_from_depth(&a, &a, W, H, &K, &behind)
            .valid
            .iter()
            .all(|&v| !v));
        // Wrong lengths: all invalid, no panic.
        assert!(flow_from_depth(&a[1..], &b, W, H, &K, &b_from_a)
            .valid
            .iter()
            .all(|&v| !v));
    }

    #[test]
    fn camera_b_from_a_composes_the_offset_camera() {
        let pa = crate::lie::se3::exp(&nalgebra::Vector6::new(0.3, -0.1, 2.0, 0.02, 0.1, -0.03));
        let pb = crate::lie::se3::exp(&nalgebra::Vector6::new(0.5, -0.05, 3.1, 0.01, 0.14, -0.02));
        let m = camera_b_from_a(&pa, &pb, -0.06);
        // A point in camera a (offset) -> world -> camera b (offset).
        let p = Vector3::new(1.0, -0.4, 7.0);
        let off = Vector3::new(-0.06, 0.0, 0.0);
        let world = pa.transform_point(&(p + off));
        let expect = pb.inverse().transform_point(&world) - off;
        assert!((m.transform_point(&p) - expect).norm() < 1e-12);
    }
}
