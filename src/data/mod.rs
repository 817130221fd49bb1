//! Data: the KITTI odometry reader, preprocessing (resize, FlowNetS
//! normalisation, binary cache), the synthetic world (`uvo synth`) and the
//! training-window sampler.

pub mod calib;
pub mod synth;
pub mod cache;
pub mod frames;
/// Until `data::flow` lands: see the file.
pub mod flow_standin;
pub mod kitti;
pub mod sampler;
