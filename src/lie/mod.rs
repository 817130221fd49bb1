//! CPU SE(3) geometry in f64, shared by data, evaluation, propagation and the
//! pose graph. Conventions: `shared/spec/uvo-math.md`.

pub mod c_format;
pub mod compound;
pub mod correlated_window;
pub mod covariance_file;
pub mod pose_file;
pub mod se3;
pub mod so3;

pub use se3::Pose;
