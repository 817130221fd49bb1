//! KITTI odometry `calib.txt`: `P0:`..`P3:` 3x4 projection matrices (and
//! `Tr:`, velodyne to camera 0), one `KEY: 12 numbers` line each, written
//! with `%e` numbers as the KITTI devkit files are.

use crate::lie::c_format::format_c_exp;
use crate::lie::pose_file::parse_numbers;
use anyhow::{bail, Context, Result};
use std::path::Path;

/// KITTI 00's left camera: fx = fy = 718.856 at 1241 x 376, principal point
/// (607.1928, 185.2157); stereo baseline 0.54 m; colour cameras 0.06 m
/// left (image_2) and 0.48 m right (image_3) of camera 0.
pub const KITTI_WIDTH: f64 = 1241.0;
pub const KITTI_HEIGHT: f64 = 376.0;
pub const KITTI_FOCAL: f64 = 718.856;
pub const KITTI_CX: f64 = 607.1928;
pub const KITTI_CY: f64 = 185.2157;
/// x offsets of cameras 0..3 in camera 0's frame (metres): P_k = K [I | -c_k].
pub const CAMERA_OFFSETS: [f64; 4] = [0.0, 0.54, -0.06, 0.48];

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// KITTI's intrinsics scaled to a `width` x `height` image.
    pub fn kitti_scaled(width: u32, height: u32) -> Self {
        let sx = width as f64 / KITTI_WIDTH;
        let sy = height as f64 / KITTI_HEIGHT;
        Intrinsics {
            fx: KITTI_FOCAL * sx,
            fy: KITTI_FOCAL * sy,
            cx: KITTI_CX * sx,
            cy: KITTI_CY * sy,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Calib {
    /// P0..P3, row-major 3x4.
    pub p: [[f64; 12]; 4],
    pub tr: Option<[f64; 12]>,
}

impl Calib {
    /// Four cameras sharing `k`, at [`CAMERA_OFFSETS`] along x.
    pub fn stereo_rig(k: Intrinsics) -> Self {
        let mut p = [[0.0; 12]; 4];
        for (i, off) in CAMERA_OFFSETS.iter().enumerate() {
            // P = K [I | t] with t = -c: the fourth column is K t = (-fx c, 0, 0).
            p[i] = [
                k.fx,
                0.0,
                k.cx,
                -k.fx * off,
                0.0,
                k.fy,
                k.cy,
                0.0,
                0.0,
                0.0,
                1.0,
                0.0,
            ];
        }
        // Nominal velodyne-to-camera axes (no lidar is simulated).
        let tr = [0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        Calib { p, tr: Some(tr) }
    }

    pub fn intrinsics(&self, camera: usize) -> Intrinsics {
        let p = &self.p[camera];
        Intrinsics {
            fx: p[0],
            fy: p[5],
            cx: p[2],
            cy: p[6],
        }
    }

    /// Projects a point given in camera 0's frame with `P_camera`; None
    /// behind the camera.
    pub fn project(&self, camera: usize, x: [f64; 3]) -> Option<[f64; 2]> {
        let p = &self.p[camera];
        let u = p[0] * x[0] + p[1] * x[1] + p[2] * x[2] + p[3];
        let v = p[4] * x[0] + p[5] * x[1] + p[6] * x[2] + p[7];
        let w = p[8] * x[0] + p[9] * x[1] + p[10] * x[2] + p[11];
        (w > 1e-9).then(|| [u / w, v / w])
    }

    pub fn format(&self) -> String {
        let mut s = String::new();
        let line = |key: &str, v: &[f64; 12]| {
            let nums: Vec<String> = v.iter().map(|x| format_c_exp(*x, 12)).collect();
            format!("{key}: {}\n", nums.join(" "))
        };
        for (i, p) in self.p.iter().enumerate() {
            s.push_str(&line(&format!("P{i}"), p));
        }
        if let Some(tr) = &self.tr {
            s.push_str(&line("Tr", tr));
        }
        s
    }

    pub fn parse(text: &str, path: &Path) -> Result<Calib> {
        let mut p: [Option<[f64; 12]>; 4] = [None; 4];
        let mut tr = None;
        for (i, line) in text.lines().enumerate() {
            let line_no = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            let Some((key, rest)) = line.split_once(':') else {
                bail!(
                    "{}:{}: expected `KEY: numbers`, found {:?}",
                    path.display(),
                    line_no,
                    line
                );
            };
            let v = parse_numbers(rest, path, line_no)?;
            let key = key.trim();
            let slot = match key {
                "P0" => &mut p[0],
                "P1" => &mut p[1],
                "P2" => &mut p[2],
                "P3" => &mut p[3],
                "Tr" => &mut tr,
                _ => continue, // other calibration keys (R_rect, Tr_imu_velo, ...) are not needed
            };
            if v.len() != 12 {
                bail!(
                    "{}:{}: {key} needs 12 numbers (3x4 row-major), found {}",
                    path.display(),
                    line_no,
                    v.len()
                );
            }
            *slot = Some(v.try_into().expect("length checked"));
        }
        let mut out = [[0.0; 12]; 4];
        for (i, slot) in p.iter().enumerate() {
            out[i] = slot.with_context(|| format!("{}: no P{i} line", path.display()))?;
        }
        Ok(Calib { p: out, tr })
    }

    pub fn read(path: &Path) -> Result<Calib> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read calibration", path.display()))?;
        Self::parse(&text, path)
    }
}
