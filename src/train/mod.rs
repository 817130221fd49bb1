//! Training: the step loop on the network's recorded forward/backward/update
//! lists, metrics log, validation with the evaluation code, checkpoints
//! (last and best, atomic), resume, interruption and bad-step handling.

pub mod batch_norm_refresh;
pub mod demo;
pub mod diverged;
pub mod flow_data;
pub mod flow_pretrain;
pub mod flow_targets;
pub mod interrupt;
pub mod learning_curve;
pub mod metrics;
pub mod options;
pub mod progress;
pub mod revision;
pub mod run_folder;
pub mod setup;
pub mod state;
pub mod step_loop;
pub mod targets;
pub mod trainer;
pub mod validation;
pub mod weight_average;

pub use diverged::Diverged;
pub use options::{AxisWeights, TrainOptions};
pub use trainer::{train, TrainOutcome};
