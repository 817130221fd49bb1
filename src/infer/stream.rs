//! The streaming API for robots: one frame in, the relative pose and its
//! covariance out, the global pose and its covariance (4th-order
//! compounding) updated. The network runs as batch 1, one step, on a plan
//! that carries its LSTM state from the final into the initial state
//! buffers on the GPU in the same submit as the forward; the 12 outputs come
//! back through the plan's staging buffers, made once, so a frame creates
//! no buffers and no host vectors.

use super::decode::decode_step;
use crate::data::frames::normalise_into;
use crate::gpu::Gpu;
use crate::lie::compound::{compound_definite, Order};
use crate::lie::correlated_window::CrossTerms;
use crate::lie::Pose;
use crate::model::network::{Network, NetworkOptions};
use crate::model::recalibration::Recalibration;
use crate::model::{Checkpoint, NetworkConfig};
use anyhow::{bail, Result};
use nalgebra::Matrix6;
use std::path::Path;
use std::sync::Arc;

/// What one frame gives (after the first).
#[derive(Clone, Debug)]
pub struct OdometryStep {
    /// Motion from the previous frame's camera to this one's, `P_{i-1}^-1 P_i`.
    pub relative: Pose,
    /// Its 6x6 covariance, left perturbation, `[rho; phi]`.
    pub covariance: Matrix6<f64>,
}

/// A visual odometry session on the GPU (the example is README's):
///
/// ```no_run
/// use uvo::gpu::Gpu;
/// use uvo::infer::Odometry;
///
/// fn main() -> anyhow::Result<()> {
///     let gpu = Gpu::new()?;
///     let mut odometry = Odometry::from_file(&gpu, "models/uvo-small.safetensors".as_ref())?;
///     let (w, h) = (odometry.config().image_width, odometry.config().image_height);
///     let frame = vec![128u8; w * h * 3]; // from the camera: RGB8, row-major, w x h
///     for _ in 0..3 {
///         if let Some(step) = odometry.step(&frame)? {
///             println!("moved {:.3} m, variance of x {:.2e}", step.relative.t.norm(), step.covariance[(0, 0)]);
///         }
///     }
///     println!("at {:?}, covariance trace {:.3e}", odometry.global_pose().t, odometry.global_covariance().trace());
///     odometry.reset()?; // a new run starts at identity
///     Ok(())
/// }
/// ```
pub struct Odometry {
    network: Network,
    /// The previous and the current frame, normalised: `[2, 3, H, W]`.
    images: Vec<f32>,
    frames_seen: u64,
    global: Pose,
    /// The global covariance with the steps taken as independent, and the
    /// cross terms of their correlation (the recalibration's lags).
    independent_covariance: Matrix6<f64>,
    cross: CrossTerms,
    global_covariance: Matrix6<f64>,
    out: [f32; 12],
    recalibration: Option<Recalibration>,
}

fn lags_of(recalibration: Option<&Recalibration>) -> &[[f64; 6]] {
    recalibration.map_or(&[], |r| r.lag_correlation.as_slice())
}

impl Odometry {
    /// The network of a checkpoint (its parameters and its recalibration of
    /// the covariances, if any; any optimizer state is ignored).
    pub fn new(gpu: &Arc<Gpu>, checkpoint: &Checkpoint) -> Result<Self> {
        let cfg: &NetworkConfig = &checkpoint.params.config;
        let network = Network::new(
            gpu,
            cfg,
            1,
            1,
            NetworkOptions {
                carry_state: true,
                ..NetworkOptions::default()
            },
        )?;
        network.set_parameters(&checkpoint.params)?;
        let images = vec![0.0; 2 * 3 * cfg.image_width * cfg.image_height];
        Ok(Self {
            network,
            images,
            frames_seen: 0,
            global: Pose::identity(),
            independent_covariance: Matrix6::zeros(),
            cross: CrossTerms::new(lags_of(checkpoint.recalibration.as_ref())),
            global_covariance: Matrix6::zeros(),
            out: [0.0; 12],
            recalibration: checkpoint.recalibration.clone(),
        })
    }

    /// Replaces the checkpoint's recalibration of the covariances (`None`:
    /// the network's own, as `--no-recalibration` gives them). It applies
    /// from the next step on: the global covariance so far is kept as it is.
    pub fn set_recalibration(&mut self, recalibration: Option<Recalibration>) {
        self.independent_covariance = self.global_covariance;
        self.cross = CrossTerms::new(lags_of(recalibration.as_ref()));
        self.recalibration = recalibration;
    }

    pub fn from_file(gpu: &Arc<Gpu>, checkpoint: &Path) -> Result<Self> {
        Self::new(gpu, &Checkpoint::load(checkpoint)?)
    }

    pub fn config(&self) -> &NetworkConfig {
        &self.network.config
    }

    /// Feeds one RGB8 frame (interleaved, row-major, at the network's
    /// width x height). The first frame only primes the pipeline and returns
    /// `None`; every later one returns the motion since the previous frame.
    pub fn step(&mut self, rgb: &[u8]) -> Result<Option<OdometryStep>> {
        let cfg = &self.network.config;
        let frame = 3 * cfg.image_width * cfg.image_height;
        if rgb.len() != frame {
            bail!(
                "odometry frame has {} bytes, the network takes {}x{} RGB ({} bytes)",
                rgb.len(),
                cfg.image_width,
                cfg.image_height,
                frame
            );
        }
        self.images.copy_within(frame.., 0);
        normalise_into(rgb, &mut self.images[frame..]);
        self.frames_seen += 1;
        if self.frames_seen == 1 {
            return Ok(None);
        }
        self.network.write_images(&self.images)?;
        self.network.forward_into(&mut self.out)?;
        let mut est = decode_step(&self.out);
        if let Some(r) = &self.recalibration {
            est.covariance = r.apply(&est.covariance);
        }
        self.independent_covariance = compound_definite(
            &self.independent_covariance,
            &est.covariance,
            &self.global,
            Order::Fourth,
        );
        self.cross.push(&self.global.adjoint(), &est.covariance);
        self.global_covariance = self.cross.added_to(&self.independent_covariance);
        self.global = self.global.compose(&est.pose);
        Ok(Some(OdometryStep {
            relative: est.pose,
            covariance: est.covariance,
        }))
    }

    /// Pose of the latest frame in the frame of the first one.
    pub fn global_pose(&self) -> &Pose {
        &self.global
    }

    /// Its covariance (left perturbation, world frame; the steps' errors
    /// correlated at the recalibration's lags, as `uvo infer`'s global covariances).
    pub fn global_covariance(&self) -> &Matrix6<f64> {
        &self.global_covariance
    }

    /// Starts over: next frame is a first frame, LSTM state and pose reset.
    pub fn reset(&mut self) -> Result<()> {
        let h = vec![0.0f32; self.network.config.lstm_hidden];
        for l in 0..self.network.config.lstm_layers {
            self.network.write_initial_state(l, &h, &h)?;
        }
        self.frames_seen = 0;
        self.global = Pose::identity();
        self.independent_covariance = Matrix6::zeros();
        self.cross = CrossTerms::new(lags_of(self.recalibration.as_ref()));
        self.global_covariance = Matrix6::zeros();
        Ok(())
    }
}
