//! The ROS 2 messages uvo publishes, serialised by hand in CDR
//! ([`super::cdr`]): `nav_msgs/msg/Odometry`,
//! `geometry_msgs/msg/PoseWithCovarianceStamped` and
//! `tf2_msgs/msg/TFMessage`, field by field in their .msg order
//! ([`super::schemas`] holds those definitions).

use super::cdr::CdrWriter;
use super::ros_frame::quaternion_xyzw;
use crate::lie::Pose;
use anyhow::{bail, Result};
use nalgebra::Vector6;

/// `builtin_interfaces/Time`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stamp {
    pub sec: i32,
    pub nanosec: u32,
}

impl Stamp {
    /// A time in seconds (non-negative, as a bag's log time must be),
    /// rounded to the nanosecond.
    pub fn from_seconds(t: f64) -> Result<Stamp> {
        if !t.is_finite() || t < 0.0 || t >= i32::MAX as f64 {
            bail!("time stamp {t} s is not in [0, 2^31) s");
        }
        let total = (t * 1e9).round() as u64;
        Ok(Stamp {
            sec: (total / 1_000_000_000) as i32,
            nanosec: (total % 1_000_000_000) as u32,
        })
    }

    pub fn nanoseconds(&self) -> u64 {
        self.sec as u64 * 1_000_000_000 + self.nanosec as u64
    }
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, PartialEq)]
pub struct Header<'a> {
    pub stamp: Stamp,
    pub frame_id: &'a str,
}

fn header(w: &mut CdrWriter, h: &Header) {
    w.i32(h.stamp.sec);
    w.u32(h.stamp.nanosec);
    w.string(h.frame_id);
}

/// `geometry_msgs/Pose`: `Point position` then `Quaternion orientation`.
fn pose(w: &mut CdrWriter, p: &Pose) {
    w.f64s(p.t.as_slice());
    w.f64s(&quaternion_xyzw(&p.r));
}

/// `geometry_msgs/PoseWithCovariance`.
fn pose_with_covariance(w: &mut CdrWriter, p: &Pose, covariance: &[f64; 36]) {
    pose(w, p);
    w.f64s(covariance);
}

/// `nav_msgs/msg/Odometry`: the pose of `child_frame_id` in the header's
/// frame, the twist `[linear; angular]` in `child_frame_id`'s axes.
pub fn odometry(
    h: &Header,
    child_frame_id: &str,
    p: &Pose,
    pose_covariance: &[f64; 36],
    twist: &Vector6<f64>,
    twist_covariance: &[f64; 36],
) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, h);
    w.string(child_frame_id);
    pose_with_covariance(&mut w, p, pose_covariance);
    w.f64s(twist.as_slice());
    w.f64s(twist_covariance);
    w.finish()
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
pub fn pose_with_covariance_stamped(h: &Header, p: &Pose, covariance: &[f64; 36]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, h);
    pose_with_covariance(&mut w, p, covariance);
    w.finish()
}

/// One `geometry_msgs/TransformStamped`: `child_frame_id`'s pose in the
/// header's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Transform<'a> {
    pub header: Header<'a>,
    pub child_frame_id: &'a str,
    pub pose: Pose,
}

/// `tf2_msgs/msg/TFMessage`.
pub fn tf_message(transforms: &[Transform]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.sequence_length(transforms.len());
    for t in transforms {
        header(&mut w, &t.header);
        w.string(t.child_frame_id);
        // geometry_msgs/Transform: Vector3 translation, Quaternion rotation.
        pose(&mut w, &t.pose);
    }
    w.finish()
}
