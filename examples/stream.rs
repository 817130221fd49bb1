//! The streaming API on a KITTI-format sequence, frame by frame, as a robot
//! would feed it: `cargo run --example stream -- CHECKPOINT DATA SEQUENCE`.
//! Prints per frame the global position and its 1-sigma translation
//! uncertainty.

use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use uvo::data::frames::resize_rgb;
use uvo::data::kitti::{Camera, KittiSequence};
use uvo::gpu::Gpu;
use uvo::infer::Odometry;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [checkpoint, data, sequence] = args.as_slice() else {
        bail!("usage: stream CHECKPOINT DATA_ROOT SEQUENCE");
    };
    let gpu = Gpu::new()?;
    let mut odometry = Odometry::from_file(&gpu, &PathBuf::from(checkpoint))?;
    let (w, h) = (
        odometry.config().image_width as u32,
        odometry.config().image_height as u32,
    );
    let seq = KittiSequence::open(&PathBuf::from(data), sequence, Camera::LeftColour)?;
    for i in 0..seq.len() {
        // A camera driver would hand over its frame here.
        let frame = resize_rgb(&seq.read_rgb(i)?, w, h);
        if let Some(step) = odometry
            .step(frame.as_raw())
            .with_context(|| format!("frame {i}"))?
        {
            let t = odometry.global_pose().t;
            let sigma = odometry.global_covariance();
            let sd = (sigma[(0, 0)] + sigma[(1, 1)] + sigma[(2, 2)])
                .max(0.0)
                .sqrt();
            println!(
                "{i:6} x {:9.3} y {:9.3} z {:9.3} m  +- {sd:.3} m  (step {:.3} m)",
                t.x,
                t.y,
                t.z,
                step.relative.t.norm()
            );
        }
    }
    Ok(())
}
