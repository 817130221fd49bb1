//! The UVO network: configuration and presets, parameters and their
//! initialisation, checkpoints, and the assembled network.

pub mod config;

pub use config::NetworkConfig;
