//! `uvo odometry`: a folder of frames from any camera through the
//! streaming network into ROS-ready files (library: `uvo::robot`).

use std::path::PathBuf;
use uvo::robot::bag::FrameIds;
use uvo::robot::run::{run as run_odometry, OdometryOptions};

#[derive(clap::Args)]
pub struct OdometryArgs {
    /// Folder of PNG or JPEG frames, in the order of their names, any resolution.
    #[arg(long)]
    pub frames: PathBuf,
    /// Output folder: poses.txt, step_cov.txt, global_cov.txt, poses.tum,
    /// poses_cov.tum, odometry.mcap, manifest.json.
    #[arg(long)]
    pub out: PathBuf,
    /// The network checkpoint.
    #[arg(long, default_value = uvo::train::demo::BUNDLED_MODEL)]
    pub checkpoint: PathBuf,
    /// The camera's intrinsics: fx,fy,cx,cy (pixels), a KITTI calib.txt or a
    /// ROS camera_info .yaml. Default: calib.txt in --frames or the folder above.
    #[arg(long)]
    pub intrinsics: Option<String>,
    /// The projection matrix P0..P3 of a KITTI calib.txt to read (2: the left
    /// colour camera, KITTI's image_2).
    #[arg(long, default_value_t = 2)]
    pub calib_camera: usize,
    /// Frame times: one number (seconds) a line, one line per frame.
    /// Default: times.txt in --frames or the folder above.
    #[arg(long, conflicts_with = "fps")]
    pub times: Option<PathBuf>,
    /// Frame rate, for frames without a times file (frame i at i / FPS s).
    #[arg(long)]
    pub fps: Option<f64>,
    /// The camera's optical frame in base_link: x,y,z,qx,qy,qz,qw (metres,
    /// quaternion). Default: same origin, axes turned to REP-103
    /// (0,0,0,-0.5,0.5,-0.5,0.5).
    #[arg(long, allow_hyphen_values = true)]
    pub extrinsic: Option<String>,
    /// Frame id of the odometry frame (base_link at the first frame).
    #[arg(long, default_value = "odom")]
    pub odom_frame: String,
    /// Frame id of the robot's body.
    #[arg(long, default_value = "base_link")]
    pub base_frame: String,
    /// Frame id of the camera's optical frame (in /tf_static).
    #[arg(long, default_value = "camera_optical_frame")]
    pub camera_frame: String,
    /// The network's own covariances, without the checkpoint's recalibration (`uvo recalibrate`).
    #[arg(long)]
    pub no_recalibration: bool,
}

pub fn run(args: OdometryArgs) -> anyhow::Result<()> {
    let mut inputs = vec![
        ("--frames", args.frames.as_path()),
        ("--checkpoint", args.checkpoint.as_path()),
    ];
    inputs.extend(args.times.iter().map(|p| ("--times", p.as_path())));
    let _claim = super::outputs::claim(&[super::outputs::folder("--out", &args.out)], &inputs)?;
    let r = run_odometry(&OdometryOptions {
        frames: args.frames,
        out: args.out.clone(),
        checkpoint: args.checkpoint,
        intrinsics: args.intrinsics,
        calib_camera: args.calib_camera,
        times: args.times,
        fps: args.fps,
        extrinsic: args.extrinsic,
        frame_ids: FrameIds {
            odom: args.odom_frame,
            base: args.base_frame,
            camera: args.camera_frame,
        },
        recalibration: !args.no_recalibration,
    })?;
    println!(
        "{} frames of {}x{}: intrinsics from {}, times from {}",
        r.frames, r.frame_size.0, r.frame_size.1, r.intrinsics_source, r.times_source
    );
    println!(
        "network view: columns {}..{}, rows {}..{} of each frame, resized to {}x{}",
        r.crop.x,
        r.crop.x + r.crop.width,
        r.crop.y,
        r.crop.y + r.crop.height,
        r.network_size.0,
        r.network_size.1
    );
    if let Some(l) = r.latency {
        println!(
            "latency per frame (crop, resize, network, covariance, messages; decoding excluded), \
             {} frames: median {:.2} ms, p99 {:.2} ms",
            l.frames, l.median_ms, l.p99_ms
        );
    }
    if let Some(ms) = r.first_step_ms {
        println!("first step (building the GPU pipelines, not in the figures): {ms:.0} ms");
    }
    println!("wrote {} files to {}", r.files.len(), args.out.display());
    Ok(())
}
