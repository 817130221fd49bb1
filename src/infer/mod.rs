//! Inference: the network's 12 numbers per step turned into relative poses
//! and covariances, whole sequences at once (`uvo infer`, validation) or
//! one frame at a time ([`Odometry`], the streaming API), and the
//! mean-motion baseline every model is compared with.

pub mod baseline;
pub mod decode;
pub mod sequence;
pub mod stream;
pub mod write;

pub use decode::StepEstimate;
pub use sequence::{Predictor, SequencePrediction};
pub use stream::{Odometry, OdometryStep};
