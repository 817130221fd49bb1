//! `--extrinsic x,y,z,qx,qy,qz,qw`: the camera's optical frame in
//! `base_link` (position in metres, Hamilton quaternion), as
//! `static_transform_publisher` takes it for `base_link` -> the camera.
//! Without it: the same origin, the axes turned from optical to REP-103
//! (`0,0,0,-0.5,0.5,-0.5,0.5`).

use super::ros_frame::{default_extrinsic, rotation_from_xyzw};
use crate::lie::Pose;
use anyhow::{bail, Result};
use nalgebra::Vector3;

/// A quaternion further than this from unit length is refused, not normalised.
pub const UNIT_TOLERANCE: f64 = 1e-3;

pub fn parse(option: Option<&str>) -> Result<Pose> {
    let Some(text) = option else {
        return Ok(default_extrinsic());
    };
    let v: Vec<f64> = text
        .split(',')
        .enumerate()
        .map(|(i, p)| {
            p.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "--extrinsic {text:?}: field {} ({:?}) is not a finite number",
                        i + 1,
                        p.trim()
                    )
                })
        })
        .collect::<Result<_>>()?;
    if v.len() != 7 {
        bail!(
            "--extrinsic {text:?}: expected 7 numbers x,y,z,qx,qy,qz,qw, found {}",
            v.len()
        );
    }
    let norm = (v[3] * v[3] + v[4] * v[4] + v[5] * v[5] + v[6] * v[6]).sqrt();
    if (norm - 1.0).abs() > UNIT_TOLERANCE {
        bail!("--extrinsic {text:?}: the quaternion's length is {norm}, not 1");
    }
    let q = [v[3] / norm, v[4] / norm, v[5] / norm, v[6] / norm];
    Ok(Pose::new(
        rotation_from_xyzw(&q),
        Vector3::new(v[0], v[1], v[2]),
    ))
}
