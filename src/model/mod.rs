//! The UVO network: configuration and presets, parameters and their
//! initialisation, checkpoints, and the assembled network.

pub mod config;
pub mod config_bounds;

pub use config::NetworkConfig;
pub mod checkpoint;
pub mod params;
pub mod tensor_file;

pub use checkpoint::Checkpoint;
pub use params::{HostTensor, Parameters};
pub mod compiled;
pub mod encoder;
pub mod flow_checkpoint;
pub mod flow_decoder;
pub mod flow_network;
pub mod flownets;
pub mod forward_file;
pub mod layers;
pub mod network;
pub mod recalibration;
pub mod timing;
