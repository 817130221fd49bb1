//! Data: the KITTI odometry reader, preprocessing (resize, FlowNetS
//! normalisation, binary cache), optical-flow files, the synthetic world
//! (`uvo synth`) and the training-window sampler.

pub mod cache;
pub mod calib;
pub mod flow;
pub mod flow_png;
pub mod frames;
/// Until `data::flow` lands: see the file.
pub mod kitti;
pub mod sampler;
pub mod synth;
