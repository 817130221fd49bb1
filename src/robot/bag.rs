//! `odometry.mcap`: a ROS 2 bag in MCAP (rosbag2's default storage since
//! Iron), profile `ros2`, messages `cdr`, schemas `ros2msg`, chunks
//! uncompressed (the `mcap` crate without its zstd / lz4 C code).
//!
//! Topics: `/uvo/odometry` (`nav_msgs/msg/Odometry`), `/uvo/pose`
//! (`geometry_msgs/msg/PoseWithCovarianceStamped`), `/tf` (`odom` ->
//! `base_link` each frame) and `/tf_static` (`base_link` -> the camera's
//! optical frame, once, latched: transient-local QoS, as `ros2 bag play`
//! must offer it for late subscribers). Each message's log and publish time
//! is its header stamp.

use super::messages::{self, Header, Stamp, Transform};
use super::schemas::{self, Schema};
use crate::lie::Pose;
use anyhow::{Context, Result};
use nalgebra::Vector6;
use std::collections::BTreeMap;
use std::io::Cursor;

pub const ODOMETRY_TOPIC: &str = "/uvo/odometry";
pub const POSE_TOPIC: &str = "/uvo/pose";
pub const TF_TOPIC: &str = "/tf";
pub const TF_STATIC_TOPIC: &str = "/tf_static";

/// The frame names of the messages.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameIds {
    pub odom: String,
    pub base: String,
    pub camera: String,
}

impl Default for FrameIds {
    fn default() -> Self {
        Self {
            odom: "odom".into(),
            base: "base_link".into(),
            camera: "camera_optical_frame".into(),
        }
    }
}

/// rosbag2's `offered_qos_profiles` (its integer form, which every
/// rosbag2 since Foxy reads): keep-last `depth`, reliable, `durability`
/// 1 = transient local or 2 = volatile, automatic liveliness, no deadline
/// or lifespan.
fn offered_qos(depth: u32, durability: u32) -> String {
    format!(
        "- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {durability}\n  \
         deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n  \
         liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n  \
         avoid_ros_namespace_conventions: false\n"
    )
}

pub struct OdometryBag {
    writer: mcap::Writer<Cursor<Vec<u8>>>,
    frames: FrameIds,
    odometry: u16,
    pose: u16,
    tf: u16,
    tf_static: u16,
    sequence: u32,
}

/// One frame's numbers, all in ROS's conventions.
pub struct FrameMessages<'a> {
    pub stamp: Stamp,
    /// `base_link` in `odom`.
    pub pose: &'a Pose,
    /// `(x, y, z, rot X, Y, Z)`, row-major.
    pub pose_covariance: &'a [f64; 36],
    /// `[linear; angular]` in `base_link`.
    pub twist: &'a Vector6<f64>,
    pub twist_covariance: &'a [f64; 36],
}

impl OdometryBag {
    pub fn new(frames: FrameIds) -> Result<Self> {
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("uvo {}", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .create(Cursor::new(Vec::new()))
            .context("MCAP: cannot start the file")?;
        let mut channel = |schema: Schema, topic: &str, qos: String| -> Result<u16> {
            let id = writer
                .add_schema(schema.name, "ros2msg", schema.text.as_bytes())
                .with_context(|| format!("MCAP: schema {}", schema.name))?;
            let metadata = BTreeMap::from([("offered_qos_profiles".to_string(), qos)]);
            writer
                .add_channel(id, topic, "cdr", &metadata)
                .with_context(|| format!("MCAP: channel {topic}"))
        };
        let odometry = channel(schemas::odometry(), ODOMETRY_TOPIC, offered_qos(10, 2))?;
        let pose = channel(
            schemas::pose_with_covariance_stamped(),
            POSE_TOPIC,
            offered_qos(10, 2),
        )?;
        let tf = channel(schemas::tf_message(), TF_TOPIC, offered_qos(100, 2))?;
        let tf_static = channel(schemas::tf_message(), TF_STATIC_TOPIC, offered_qos(1, 1))?;
        Ok(Self {
            writer,
            frames,
            odometry,
            pose,
            tf,
            tf_static,
            sequence: 0,
        })
    }

    fn write(&mut self, channel: u16, stamp: Stamp, data: &[u8]) -> Result<()> {
        let t = stamp.nanoseconds();
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: self.sequence,
                    log_time: t,
                    publish_time: t,
                },
                data,
            )
            .context("MCAP: cannot write a message")?;
        self.sequence += 1;
        Ok(())
    }

    /// `/tf_static`: the camera's optical frame in `base_link`.
    pub fn write_extrinsic(&mut self, stamp: Stamp, camera_in_base: &Pose) -> Result<()> {
        let data = messages::tf_message(&[Transform {
            header: Header {
                stamp,
                frame_id: &self.frames.base,
            },
            child_frame_id: &self.frames.camera,
            pose: *camera_in_base,
        }]);
        self.write(self.tf_static, stamp, &data)
    }

    /// `/uvo/odometry`, `/uvo/pose` and `/tf` of one frame.
    pub fn write_frame(&mut self, m: &FrameMessages) -> Result<()> {
        let h = Header {
            stamp: m.stamp,
            frame_id: &self.frames.odom,
        };
        let odometry = messages::odometry(
            &h,
            &self.frames.base,
            m.pose,
            m.pose_covariance,
            m.twist,
            m.twist_covariance,
        );
        let pose = messages::pose_with_covariance_stamped(&h, m.pose, m.pose_covariance);
        let tf = messages::tf_message(&[Transform {
            header: h.clone(),
            child_frame_id: &self.frames.base,
            pose: *m.pose,
        }]);
        self.write(self.odometry, m.stamp, &odometry)?;
        self.write(self.pose, m.stamp, &pose)?;
        self.write(self.tf, m.stamp, &tf)
    }

    /// The whole file (summary, indexes, statistics written).
    pub fn finish(mut self) -> Result<Vec<u8>> {
        self.writer
            .finish()
            .context("MCAP: cannot finish the file")?;
        Ok(self.writer.into_inner().into_inner())
    }
}
