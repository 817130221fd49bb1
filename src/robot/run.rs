//! `uvo odometry`: a folder of frames from any camera through the
//! streaming [`Odometry`], one frame at a time, into the files robots'
//! tools read ([`super::outputs`]).
//!
//! Everything that can be refused is checked before the network is made:
//! the frames (one size, readable headers), the intrinsics and the crop
//! they give ([`super::field_of_view`]), the times, the extrinsic. A frame
//! that fails to decode later stops the run by its name; nothing is
//! written unless the whole sequence ran.

use super::bag::{FrameIds, FrameMessages, OdometryBag};
use super::field_of_view::{crop_and_resize, crop_for, Crop, View};
use super::latency::{summarise, Latency};
use super::messages::Stamp;
use super::outputs::{self, OdometryFiles};
use super::ros_frame::{base_pose, body_twist, pose_covariance, row_major, twist_covariance};
use super::tum::{format_tum, format_tum_with_covariance};
use super::{extrinsic, frame_folder, intrinsics_source, timestamps};
use crate::gpu::Gpu;
use crate::infer::Odometry;
use crate::lie::covariance_file::format_covariances;
use crate::lie::pose_file::format_poses;
use crate::lie::Pose;
use crate::model::Checkpoint;
use anyhow::{Context, Result};
use nalgebra::{Matrix6, Vector6};
use std::path::PathBuf;
use std::time::Instant;

pub struct OdometryOptions {
    pub frames: PathBuf,
    pub out: PathBuf,
    pub checkpoint: PathBuf,
    /// `fx,fy,cx,cy` or a file ([`intrinsics_source`]).
    pub intrinsics: Option<String>,
    /// Which `P` of a KITTI calib.txt.
    pub calib_camera: usize,
    pub times: Option<PathBuf>,
    pub fps: Option<f64>,
    /// `x,y,z,qx,qy,qz,qw` ([`extrinsic`]).
    pub extrinsic: Option<String>,
    pub frame_ids: FrameIds,
    /// Apply the checkpoint's recalibration of the covariances (`uvo recalibrate`).
    pub recalibration: bool,
}

pub struct OdometryRun {
    pub frames: usize,
    pub frame_size: (u32, u32),
    pub network_size: (usize, usize),
    pub crop: Crop,
    pub intrinsics_source: String,
    pub times_source: String,
    /// Over the frames after the second: the first only primes the network
    /// and the second's step also builds the GPU pipelines (`first_step_ms`).
    pub latency: Option<Latency>,
    pub first_step_ms: Option<f64>,
    pub files: Vec<PathBuf>,
}

/// The twist covariance of a frame with no step before it (frame 0): ROS's
/// "unknown" mark, -1 in the first element.
fn unknown_covariance() -> [f64; 36] {
    let mut c = [0.0; 36];
    c[0] = -1.0;
    c
}

pub fn run(o: &OdometryOptions) -> Result<OdometryRun> {
    let folder = frame_folder::open(&o.frames)?;
    let (width, height) = (folder.width, folder.height);
    let found = intrinsics_source::resolve(
        o.intrinsics.as_deref(),
        &o.frames,
        o.calib_camera,
        (width, height),
    )?;
    let crop = crop_for(&found.intrinsics, width, height, &View::trained())
        .with_context(|| format!("intrinsics from {}", found.source))?;
    let times = timestamps::resolve(o.times.as_deref(), o.fps, &o.frames, folder.frames.len())?;
    let stamps = times
        .seconds
        .iter()
        .map(|t| Stamp::from_seconds(*t))
        .collect::<Result<Vec<_>>>()
        .with_context(|| format!("times from {}", times.source))?;
    let extrinsic = extrinsic::parse(o.extrinsic.as_deref())?;
    let checkpoint = Checkpoint::load(&o.checkpoint)
        .with_context(|| format!("--checkpoint {}", o.checkpoint.display()))?;

    let gpu = Gpu::new()?;
    let mut odometry = Odometry::new(&gpu, &checkpoint)?;
    if !o.recalibration {
        odometry.set_recalibration(None);
    }
    let (nw, nh) = (
        odometry.config().image_width,
        odometry.config().image_height,
    );
    let mut bag = OdometryBag::new(o.frame_ids.clone())?;
    bag.write_extrinsic(stamps[0], &extrinsic)?;

    let n = folder.frames.len();
    let mut camera_poses: Vec<Pose> = Vec::with_capacity(n);
    let mut base_poses: Vec<Pose> = Vec::with_capacity(n);
    let mut step_covariances: Vec<Matrix6<f64>> = Vec::with_capacity(n - 1);
    let mut global_covariances: Vec<Matrix6<f64>> = Vec::with_capacity(n);
    let mut ros_covariances: Vec<Matrix6<f64>> = Vec::with_capacity(n);
    let mut latencies_ms = Vec::with_capacity(n - 1);
    for (i, path) in folder.frames.iter().enumerate() {
        let frame = frame_folder::load(path, width, height)?;
        // Timed: what a node does between a decoded frame and its messages.
        let start = Instant::now();
        let input = crop_and_resize(&frame, &crop, nw as u32, nh as u32);
        let step = odometry
            .step(input.as_raw())
            .with_context(|| format!("{}: odometry step", path.display()))?;
        let global = *odometry.global_pose();
        let global_cov = *odometry.global_covariance();
        let base = base_pose(&global, &extrinsic);
        let ros_cov = pose_covariance(&global_cov, &global, &extrinsic);
        let (twist, twist_cov) = match &step {
            Some(s) => {
                let dt = times.seconds[i] - times.seconds[i - 1];
                (
                    body_twist(&s.relative, &extrinsic, dt),
                    row_major(&twist_covariance(
                        &s.covariance,
                        &s.relative,
                        &extrinsic,
                        dt,
                    )),
                )
            }
            None => (Vector6::zeros(), unknown_covariance()),
        };
        bag.write_frame(&FrameMessages {
            stamp: stamps[i],
            pose: &base,
            pose_covariance: &row_major(&ros_cov),
            twist: &twist,
            twist_covariance: &twist_cov,
        })?;
        if i > 0 {
            latencies_ms.push(start.elapsed().as_secs_f64() * 1e3);
        }
        if let Some(s) = step {
            step_covariances.push(s.covariance);
        }
        camera_poses.push(global);
        base_poses.push(base);
        global_covariances.push(global_cov);
        ros_covariances.push(ros_cov);
    }

    let files = OdometryFiles {
        poses: format_poses(&camera_poses),
        step_covariances: format_covariances(&step_covariances),
        global_covariances: format_covariances(&global_covariances),
        tum: format_tum(&times.seconds, &base_poses),
        tum_with_covariance: format_tum_with_covariance(
            &times.seconds,
            &base_poses,
            &ros_covariances,
        ),
        mcap: bag.finish()?,
    };
    let first_step_ms = latencies_ms.first().copied();
    let latency = summarise(latencies_ms.get(1..).unwrap_or(&[]));
    let detail = serde_json::json!({
        "frames": n,
        "frame_size": [width, height],
        "network_size": [nw, nh],
        "crop": {"x": crop.x, "y": crop.y, "width": crop.width, "height": crop.height},
        "intrinsics": found.source,
        "times": times.source,
        "latency_ms": latency.map(|l| serde_json::json!({
            "frames": l.frames, "median": l.median_ms, "p99": l.p99_ms
        })),
        "first_step_ms": first_step_ms,
    });
    let paths = outputs::write(&o.out, &files, detail)?;
    Ok(OdometryRun {
        frames: n,
        frame_size: (width, height),
        network_size: (nw, nh),
        crop,
        intrinsics_source: found.source,
        times_source: times.source,
        latency,
        first_step_ms,
        files: paths,
    })
}
