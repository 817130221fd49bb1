//! Data: the KITTI odometry reader, preprocessing (resize, FlowNetS
//! normalisation, binary cache), optical-flow files, the synthetic world
//! (`uvo synth`), the training-window sampler (with turn-balanced draws) and the frames of whole
//! sequences at the network's size (`sequences`).

pub mod cache;
pub mod calib;
pub mod flow;
pub mod flow_png;
pub mod frames;
pub mod kitti;
pub mod sampler;
pub mod sequences;
pub mod synth;
pub mod turn_balance;
